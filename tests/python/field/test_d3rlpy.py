"""The engine's CQL and BCQ (models/offline_baselines.h, through maorl.cql_loss,
maorl.bc_loss, maorl.bcq_actions and maorl.bcq_q_loss) against d3rlpy 2.8.1's
DiscreteCQL and DiscreteBCQ themselves, for the same weights and minibatch.

d3rlpy's networks are built from its own configs with VectorEncoderFactory
(hidden_units=[32], ReLU), which is the engine's 3-32-3 MLP: encoder
Linear(3, 32) + ReLU, head `_fc` Linear(32, 3). The engine's flat parameters
(maorl.mlp_layout: W0, b0, W1, b1, torch's nn.Linear layout) are copied into
them. Minibatches are rows of the engine's own n-step datasets (v0,
lava moves included), from the 1-, 2- and 3-step datasets at once, so live
rows of one minibatch bootstrap with gamma, gamma^2 and gamma^3, and some rows are terminal), given
to d3rlpy as a TorchMiniBatch whose `intervals` are the rows' step counts:
d3rlpy discounts the bootstrap by gamma ** intervals, the engine by its per-row
discount gamma^k, so both see the same n-step targets.

Where the two differ (docs/baselines.md "d3rlpy parity"):
- The TD term. d3rlpy takes the Huber loss (beta 1) of the TD error, the
  engine the squared error (PyTorch MSELoss). Where every |TD error| < 1 the
  Huber loss is exactly half the squared one, so the engine's
  L = L_DQN + alpha R equals 2 * (d3rlpy's loss at alpha / 2), value and
  gradient; the tests pick rewards that put every row there and also show
  the difference outside it.
- BCQ's imitator. d3rlpy's default (share_encoder=True) puts the imitator's
  head on the Q network's encoder; the engine has a separate BC network, as
  d3rlpy's share_encoder=False. With share_encoder=False the whole BC part is
  compared; with the default, the BC network's first layer is set to the Q
  encoder's, so the logits, the constrained actions and the BC loss coincide,
  and the gradient on the shared encoder is the sum of the two gradients the
  engine keeps apart.

Tolerances (float32 on both sides, different summation orders; the engine's
log-sum-exp is taken in double): values to rtol 1e-5 (the largest seen is
1.5e-6, the TD loss), gradients to 5e-5 of the gradient's largest entry per
comparison (the largest seen is 6.4e-6: the TD errors, 0.05 to 0.95, are
differences of targets up to about 40, so each side's float32 rounding of a
target, about 2e-6, is a few 1e-6 of an error; the conservative and BC
gradients agree to 3e-6 and 1.4e-7). Actions are compared exactly.
"""
import math
import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", message="Gym has been unmaintained")
import d3rlpy  # noqa: E402
import torch  # noqa: E402
from d3rlpy.models.encoders import VectorEncoderFactory  # noqa: E402
from d3rlpy.models.torch.imitators import compute_discrete_imitation_loss  # noqa: E402
from d3rlpy.torch_utility import TorchMiniBatch  # noqa: E402

import maorl  # noqa: E402

GAMMA = 0.98
HIDDEN = 32
ACTIONS = 3
BATCH = 32
LAYOUT = maorl.mlp_layout(HIDDEN)
PARAMS = sum(int(np.prod(shape)) for _, _, shape in LAYOUT)
VALUE_RTOL = 1e-5
GRAD_RTOL = 5e-5


# ---- the engine's parameters <-> torch modules ---------------------------------------------

def unpack(flat):
    return {name: flat[offset:offset + int(np.prod(shape))].reshape(shape) for name, offset, shape in LAYOUT}


def linears(encoder_and_head):
    """The (first, second) nn.Linear of an encoder + head module (DiscreteMeanQFunction or CategoricalPolicy)."""
    encoder = encoder_and_head._encoder._layers
    assert isinstance(encoder[0], torch.nn.Linear) and isinstance(encoder[1], torch.nn.ReLU) and len(encoder) == 2
    return encoder[0], encoder_and_head._fc


def load(module, flat):
    first, second = linears(module)
    p = unpack(np.asarray(flat, dtype=np.float32))
    with torch.no_grad():
        first.weight.copy_(torch.from_numpy(p["W0"].copy()))
        first.bias.copy_(torch.from_numpy(p["b0"].copy()))
        second.weight.copy_(torch.from_numpy(p["W1"].copy()))
        second.bias.copy_(torch.from_numpy(p["b1"].copy()))


def gradient(module):
    """The .grad of a module's parameters in the engine's flat layout (zeros where none flowed)."""
    first, second = linears(module)
    parts = []
    for t in (first.weight, first.bias, second.weight, second.bias):
        parts.append(np.zeros(t.numel(), np.float32) if t.grad is None else t.grad.detach().numpy().ravel())
    return np.concatenate(parts)


def zero_grad(*modules):
    for m in modules:
        for p in m.parameters():
            p.grad = None


def random_params(rng, spread):
    """PyTorch-initialised-like weights, widened by `spread` so Q-values and logits differ across actions."""
    flat = np.empty(PARAMS, np.float32)
    for name, offset, shape in LAYOUT:
        fan_in = 3 if name.endswith("0") else HIDDEN
        bound = spread / math.sqrt(fan_in)
        flat[offset:offset + int(np.prod(shape))] = rng.uniform(-bound, bound, int(np.prod(shape)))
    return flat


# ---- d3rlpy's algorithms and the minibatch -------------------------------------------------

def encoder_factory():
    return VectorEncoderFactory(hidden_units=[HIDDEN], activation="relu")


def cql_impl(alpha):
    algo = d3rlpy.algos.DiscreteCQLConfig(encoder_factory=encoder_factory(), gamma=GAMMA, alpha=alpha).create(device="cpu:0")
    algo.create_impl((3,), ACTIONS)
    return algo.impl


def bcq_impl(threshold, beta, share_encoder):
    algo = d3rlpy.algos.DiscreteBCQConfig(encoder_factory=encoder_factory(), gamma=GAMMA, action_flexibility=threshold,
                                          beta=beta, share_encoder=share_encoder).create(device="cpu:0")
    algo.create_impl((3,), ACTIONS)
    return algo.impl


@pytest.fixture(scope="module")
def rows():
    """The rows of the engine's 1-, 2- and 3-step datasets together (a dataset's live rows all span n steps)."""
    parts = [maorl.dataset("v0", n_step=n, include_lava_actions=True, gamma=GAMMA) for n in (1, 2, 3)]
    return {k: np.concatenate([np.array(d[k]) for d in parts]) for k in parts[0]}


def minibatch(rows, rng, size=BATCH, terminal_rows=6):
    """`size` rows, `terminal_rows` of them terminal; the live rows span 1, 2 and 3 steps."""
    done = np.flatnonzero(rows["done"])
    pick = list(rng.choice(done, terminal_rows, replace=False))
    live = size - terminal_rows
    for k in (1, 2, 3):
        pool = np.flatnonzero(~rows["done"] & (rows["steps"] == k))
        pick += list(rng.choice(pool, live // 3 + (1 if k <= live % 3 else 0), replace=False))
    pick = np.array(pick)
    rng.shuffle(pick)
    b = {k: v[pick] for k, v in rows.items()}
    b["discount"] = (GAMMA ** b["steps"].astype(np.float64)).astype(np.float32)
    assert b["done"].sum() == terminal_rows and set(b["steps"][~b["done"]].tolist()) == {1, 2, 3}
    return b


def engine_batch(b):
    return b["s"], b["a"], b["r"], b["ns"], b["done"], b["discount"]


def torch_batch(b):
    col = lambda x, dtype: torch.from_numpy(np.asarray(x, dtype=dtype).reshape(-1, 1))
    actions = col(b["a"], np.int64)
    return TorchMiniBatch(observations=torch.from_numpy(b["s"].astype(np.float32)), actions=actions,
                          rewards=col(b["r"], np.float32), next_observations=torch.from_numpy(b["ns"].astype(np.float32)),
                          next_actions=torch.zeros_like(actions), returns_to_go=torch.zeros(len(b["a"]), 1),
                          terminals=col(b["done"], np.float32), intervals=col(b["steps"], np.float32), device="cpu:0")


def td_errors_in(b, params, target_params, low, high, rng, targets=None):
    """Sets the batch's rewards so that every TD error Q(s, a) - y has magnitude in [low, high).

    y = r + discount (1 - done) Q'(s', a*) is linear in r, so r = Q(s, a) - y(r = 0) - e gives the error e.
    targets(batch) -> y: the Double DQN's by default.
    """
    if targets is None:
        targets = lambda batch: maorl.dqn_targets(params, *engine_batch(batch), target_params=target_params)
    y0 = targets(dict(b, r=np.zeros_like(b["r"])))
    q = maorl.mlp_forward(params, b["s"])[np.arange(len(b["a"])), b["a"]]
    e = rng.uniform(low, high, len(b["a"])) * rng.choice([-1.0, 1.0], len(b["a"]))
    b = dict(b, r=(q - y0 - e).astype(np.float32))
    errors = q - targets(b)
    assert np.all(np.abs(errors) >= low * 0.999) and np.all(np.abs(errors) < high)
    return b, errors


def assert_value(ours, theirs, what):
    assert math.isclose(float(ours), float(theirs), rel_tol=VALUE_RTOL, abs_tol=1e-7), "%s: ours %r, d3rlpy %r" % (
        what, float(ours), float(theirs))


def assert_gradient(ours, theirs, what):
    scale = float(np.max(np.abs(theirs)))
    assert scale > 0, what
    worst = float(np.max(np.abs(np.asarray(ours) - theirs)))
    assert worst <= GRAD_RTOL * scale, "%s: largest difference %.3g of a gradient of largest entry %.3g" % (what, worst, scale)


def weights(seed):
    rng = np.random.default_rng(seed)
    params = random_params(rng, 3.0)
    target = (params + random_params(rng, 0.3)).astype(np.float32)  # a target network apart from the online one
    return rng, params, target


# ---- CQL -----------------------------------------------------------------------------------

def d3rlpy_cql(impl, params, target, b):
    """d3rlpy's targets, loss, TD loss, conservative loss and gradient (over the Q network) for one batch."""
    q_func = impl._modules.q_funcs[0]
    load(q_func, params)
    load(impl._modules.targ_q_funcs[0], target)
    zero_grad(q_func)
    tb = torch_batch(b)
    q_tpn = impl.compute_target(tb)
    out = impl.compute_loss(tb, q_tpn)
    out.loss.backward()
    y = (tb.rewards + GAMMA ** tb.intervals * q_tpn * (1 - tb.terminals)).detach().numpy().ravel()
    return y, out, gradient(q_func)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("alpha", [1.0, 0.5, 4.0])
def test_cql_loss_and_gradient_equal_discrete_cql_where_huber_is_half_the_square(rows, seed, alpha):
    rng, params, target = weights(seed)
    b, _ = td_errors_in(minibatch(rows, rng), params, target, 0.05, 0.95, rng)
    loss, squared_error, regulariser, grad = maorl.cql_loss(params, *engine_batch(b), target_params=target, alpha=alpha)

    # The engine's loss at alpha is twice d3rlpy's at alpha / 2, value and gradient.
    y, out, theirs = d3rlpy_cql(cql_impl(alpha / 2), params, target, b)
    assert_value(maorl.dqn_targets(params, *engine_batch(b), target_params=target)[0], y[0], "target row 0")
    np.testing.assert_allclose(maorl.dqn_targets(params, *engine_batch(b), target_params=target), y, rtol=VALUE_RTOL, atol=1e-6)
    assert_value(regulariser, out.conservative_loss.item(), "conservative term")
    assert_value(squared_error, 2 * out.td_loss.item(), "squared error = 2 Huber")
    assert_value(loss, 2 * out.loss.item(), "loss")
    assert_gradient(grad, 2 * theirs, "gradient")
    # The regulariser alone binds (it is not a rounding error of the TD part).
    assert regulariser > 0.1 and alpha * regulariser > 0.1 * squared_error


@pytest.mark.parametrize("seed", [10, 11, 12])
def test_the_conservative_term_and_its_gradient_equal_discrete_cqls_alone(rows, seed):
    """The conservative term's gradient, TD rows of any size: ours(alpha=1) - ours(alpha=0) against d3rlpy's."""
    rng, params, target = weights(seed)
    b = minibatch(rows, rng)
    _, _, regulariser, with_term = maorl.cql_loss(params, *engine_batch(b), target_params=target, alpha=1.0)
    _, _, _, without = maorl.cql_loss(params, *engine_batch(b), target_params=target, alpha=0.0)
    impl = cql_impl(1.0)
    q_func = impl._modules.q_funcs[0]
    load(q_func, params)
    zero_grad(q_func)
    tb = torch_batch(b)
    conservative = impl._compute_conservative_loss(tb.observations, tb.actions.long())
    conservative.backward()
    assert_value(regulariser, conservative.item(), "conservative term")
    assert_gradient(with_term - without, gradient(q_func), "conservative gradient")


@pytest.mark.parametrize("seed", [20, 21])
def test_outside_the_quadratic_region_the_td_terms_differ_as_huber_and_square(rows, seed):
    """The difference stated plainly: with |TD error| >= 1 d3rlpy's TD term is Huber, the engine's squared."""
    rng, params, target = weights(seed)
    b, errors = td_errors_in(minibatch(rows, rng), params, target, 1.5, 4.0, rng)
    _, squared_error, regulariser, _ = maorl.cql_loss(params, *engine_batch(b), target_params=target)
    _, out, _ = d3rlpy_cql(cql_impl(1.0), params, target, b)
    assert_value(squared_error, np.mean(errors.astype(np.float64) ** 2), "squared error")
    assert_value(out.td_loss.item(), np.mean(np.abs(errors.astype(np.float64)) - 0.5), "d3rlpy's Huber loss")
    assert out.td_loss.item() < 0.4 * squared_error
    assert_value(regulariser, out.conservative_loss.item(), "conservative term")


def cql_mutant(params, b, target, alpha):
    """A CQL loss whose regulariser lacks the data action's term -Q(s, a_data), in torch on the same weights."""
    impl = cql_impl(alpha / 2)
    q_func = impl._modules.q_funcs[0]
    load(q_func, params)
    zero_grad(q_func)
    tb = torch_batch(b)
    q = q_func(tb.observations).q_value
    data_q = q.gather(1, tb.actions.long()).mean()
    loss, squared_error, regulariser, grad = maorl.cql_loss(params, *engine_batch(b), target_params=target, alpha=alpha)
    (alpha * data_q).backward()
    return regulariser + data_q.item(), loss + alpha * data_q.item(), grad + gradient(q_func)


def test_a_regulariser_without_the_data_action_term_fails_the_comparison(rows):
    rng, params, target = weights(0)
    b, _ = td_errors_in(minibatch(rows, rng), params, target, 0.05, 0.95, rng)
    regulariser, loss, grad = cql_mutant(params, b, target, 1.0)
    _, out, theirs = d3rlpy_cql(cql_impl(0.5), params, target, b)
    with pytest.raises(AssertionError):
        assert_value(regulariser, out.conservative_loss.item(), "mutant conservative term")
    with pytest.raises(AssertionError):
        assert_value(loss, 2 * out.loss.item(), "mutant loss")
    with pytest.raises(AssertionError):
        assert_gradient(grad, 2 * theirs, "mutant gradient")


# ---- BCQ -----------------------------------------------------------------------------------

def lattice_states(rng, count):
    """Random poses of the 21 x 21 grid as the engine observes them: [x - 10, y - 10, dir - 1]."""
    return np.stack([rng.integers(-9, 10, count), rng.integers(-9, 10, count), rng.integers(-1, 3, count)], 1).astype(np.float32)


def load_bcq(impl, params, target, bc_params, share_encoder):
    load(impl._modules.q_funcs[0], params)
    load(impl._modules.targ_q_funcs[0], target)
    imitator = impl._modules.imitator
    if share_encoder:
        # Only the head is the imitator's own; the encoder is the Q network's.
        assert imitator._encoder is impl._modules.q_funcs[0]._encoder
        p = unpack(bc_params)
        with torch.no_grad():
            imitator._fc.weight.copy_(torch.from_numpy(p["W1"].copy()))
            imitator._fc.bias.copy_(torch.from_numpy(p["b1"].copy()))
    else:
        assert imitator._encoder is not impl._modules.q_funcs[0]._encoder
        load(imitator, bc_params)


def shared_bc_params(params, bc_params):
    """The engine's BC network equal to d3rlpy's shared-encoder imitator: the Q network's first layer, the BC head."""
    out = np.array(bc_params, np.float32)
    first = LAYOUT[2][1]  # W1's offset: W0 and b0 come before it
    out[:first] = params[:first]
    return out


def bcq_targets(params, bc_params, target, threshold=0.3):
    return lambda batch: maorl.bcq_q_loss(params, bc_params, *engine_batch(batch), target_params=target, threshold=threshold)[1]


def bc_weights(seed):
    rng, params, target = weights(seed)
    # A wide BC head so G is far from uniform and the threshold excludes actions often.
    return rng, params, target, random_params(rng, 4.0)


@pytest.mark.parametrize("share_encoder", [False, True])
@pytest.mark.parametrize("threshold", [0.1, 0.3, 0.6, 0.9])
def test_bcq_greedy_action_equals_discrete_bcqs(share_encoder, threshold):
    rng, params, target, bc_params = bc_weights(30)
    if share_encoder:
        bc_params = shared_bc_params(params, bc_params)
    impl = bcq_impl(threshold, 0.5, share_encoder)
    load_bcq(impl, params, target, bc_params, share_encoder)
    states = lattice_states(rng, 4000)
    q = maorl.mlp_forward(params, states)
    logits = maorl.mlp_forward(bc_params, states)
    with torch.no_grad():
        x = torch.from_numpy(states)
        # torch's Categorical keeps its logits normalised: log G = l - logsumexp(l).
        log_g = torch.log_softmax(torch.from_numpy(logits), 1).numpy()
        np.testing.assert_allclose(impl._modules.imitator(x).logits.numpy(), log_g, rtol=1e-5, atol=1e-4)
        theirs = impl.inner_predict_best_action(x).numpy()
    ours = maorl.bcq_actions(q, logits, threshold)
    changed = int(np.sum(ours != np.argmax(q, 1)))
    assert changed > 100, "the constraint changes only %d of %d actions" % (changed, len(states))
    np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("share_encoder", [False, True])
@pytest.mark.parametrize("seed", [40, 41, 42])
def test_bcq_targets_and_q_loss_equal_discrete_bcqs(rows, share_encoder, seed):
    rng, params, target, bc_params = bc_weights(seed)
    if share_encoder:
        bc_params = shared_bc_params(params, bc_params)
    threshold = 0.3
    b, _ = td_errors_in(minibatch(rows, rng), params, target, 0.05, 0.95, rng, bcq_targets(params, bc_params, target))
    loss, y, grad = maorl.bcq_q_loss(params, bc_params, *engine_batch(b), target_params=target, threshold=threshold)
    impl = bcq_impl(threshold, 0.5, share_encoder)
    load_bcq(impl, params, target, bc_params, share_encoder)
    q_func = impl._modules.q_funcs[0]
    zero_grad(q_func, impl._modules.imitator)
    tb = torch_batch(b)
    q_tpn = impl.compute_target(tb)
    out = impl.compute_loss(tb, q_tpn)
    theirs_y = (tb.rewards + GAMMA ** tb.intervals * q_tpn * (1 - tb.terminals)).detach().numpy().ravel()
    np.testing.assert_allclose(y, theirs_y, rtol=VALUE_RTOL, atol=1e-6)
    # The constraint must matter for the targets: some rows bootstrap from another action than the plain argmax.
    unconstrained = maorl.dqn_targets(params, *engine_batch(b), target_params=target)
    assert np.sum(~np.isclose(unconstrained, y) & ~b["done"]) >= 1
    assert_value(loss, 2 * out.td_loss.item(), "Q loss = 2 Huber")
    out.td_loss.backward()
    if share_encoder:
        assert_gradient(grad, 2 * gradient(q_func), "Q gradient")
    else:
        assert_gradient(grad, 2 * gradient(q_func), "Q gradient")
        assert not np.any(gradient(impl._modules.imitator)), "the TD loss reaches a separate imitator"


def d3rlpy_imitation(impl, b, beta):
    imitator = impl._modules.imitator
    zero_grad(imitator)
    tb = torch_batch(b)
    out = compute_discrete_imitation_loss(policy=imitator, x=tb.observations, action=tb.actions.long(), beta=beta)
    # The same loss as DiscreteBCQImpl.compute_loss adds to its TD loss.
    assert_value(impl.compute_loss(tb, impl.compute_target(tb)).imitator_loss.item(), out.loss.item(), "imitator loss in the impl")
    out.loss.backward()
    return out, gradient(imitator)


@pytest.mark.parametrize("seed", [50, 51, 52])
def test_bc_cross_entropy_and_gradient_equal_discrete_bcqs_imitator_loss_at_beta_zero(rows, seed):
    rng, params, target, bc_params = bc_weights(seed)
    b = minibatch(rows, rng)
    loss, grad = maorl.bc_loss(bc_params, b["s"], b["a"], beta=0.0)
    impl = bcq_impl(0.3, 0.0, False)
    load_bcq(impl, params, target, bc_params, False)
    out, theirs = d3rlpy_imitation(impl, b, 0.0)
    assert_value(loss, out.imitation_loss.item(), "cross-entropy")
    assert_value(loss, out.loss.item(), "BC loss at beta 0")
    assert_gradient(grad, theirs, "BC gradient at beta 0")


@pytest.mark.parametrize("beta", [0.5, 2.0])
@pytest.mark.parametrize("seed", [50, 51])
def test_the_bc_penalties_differ_the_engines_on_logits_d3rlpys_on_log_probabilities(rows, beta, seed):
    """The difference stated plainly: d3rlpy penalises beta mean((log G)^2), the engine beta mean(l^2).

    torch's Categorical(logits=l).logits is l - logsumexp(l), and compute_discrete_imitation_loss squares
    that; the engine squares the network's raw outputs l. The cross-entropy is the same.
    """
    rng, params, target, bc_params = bc_weights(seed)
    b = minibatch(rows, rng)
    impl = bcq_impl(0.3, beta, False)
    load_bcq(impl, params, target, bc_params, False)
    out, _ = d3rlpy_imitation(impl, b, beta)
    ours, _ = maorl.bc_loss(bc_params, b["s"], b["a"], beta=beta)
    cross_entropy, _ = maorl.bc_loss(bc_params, b["s"], b["a"], beta=0.0)
    logits = maorl.mlp_forward(bc_params, b["s"]).astype(np.float64)
    log_g = logits - np.log(np.sum(np.exp(logits - logits.max(1, keepdims=True)), 1, keepdims=True)) - logits.max(1, keepdims=True)
    assert_value(out.imitation_loss.item(), cross_entropy, "cross-entropy")
    assert_value(out.loss.item(), cross_entropy + beta * np.mean(log_g ** 2), "d3rlpy: penalty on log G")
    assert_value(ours, cross_entropy + beta * np.mean(logits ** 2), "engine: penalty on l")
    assert not math.isclose(ours, out.loss.item(), rel_tol=1e-3)


@pytest.mark.xfail(strict=True, reason="the engine's BC penalty is beta mean(l^2) of the raw logits, d3rlpy's "
                   "beta mean((log G)^2) of the log-probabilities (docs/baselines.md 'd3rlpy parity')")
def test_bc_loss_equals_discrete_bcqs_at_its_default_beta(rows):
    rng, params, target, bc_params = bc_weights(53)
    b = minibatch(rows, rng)
    impl = bcq_impl(0.3, 0.5, False)
    load_bcq(impl, params, target, bc_params, False)
    out, theirs = d3rlpy_imitation(impl, b, 0.5)
    loss, grad = maorl.bc_loss(bc_params, b["s"], b["a"], beta=0.5)
    assert_value(loss, out.loss.item(), "BC loss at beta 0.5")
    assert_gradient(grad, theirs, "BC gradient at beta 0.5")


@pytest.mark.parametrize("seed", [60, 61])
def test_with_a_shared_encoder_the_encoder_gradient_is_the_sum_of_the_two_the_engine_keeps_apart(rows, seed):
    """d3rlpy's default BCQ: the imitator loss's gradient lands on the Q encoder, beside the TD gradient."""
    rng, params, target, bc_params = bc_weights(seed)
    bc_params = shared_bc_params(params, bc_params)
    b, _ = td_errors_in(minibatch(rows, rng), params, target, 0.05, 0.95, rng, bcq_targets(params, bc_params, target))
    _, _, q_grad = maorl.bcq_q_loss(params, bc_params, *engine_batch(b), target_params=target)
    # At beta 0, where the BC losses are equal (the penalties differ; see above).
    bc_loss, bc_grad = maorl.bc_loss(bc_params, b["s"], b["a"], beta=0.0)
    impl = bcq_impl(0.3, 0.0, True)
    load_bcq(impl, params, target, bc_params, True)
    q_func, imitator = impl._modules.q_funcs[0], impl._modules.imitator
    zero_grad(q_func, imitator)
    tb = torch_batch(b)
    out = impl.compute_loss(tb, impl.compute_target(tb))
    assert_value(bc_loss, out.imitator_loss.item(), "BC loss, shared encoder")
    (2 * out.td_loss + out.imitator_loss).backward()
    encoder = LAYOUT[2][1]
    # On the encoder: the engine's Q gradient plus its BC network's first-layer gradient.
    assert_gradient(q_grad[:encoder] + bc_grad[:encoder], gradient(q_func)[:encoder], "shared encoder gradient")
    assert_gradient(q_grad[encoder:], gradient(q_func)[encoder:], "Q head gradient")
    first, head = linears(imitator)
    theirs_head = np.concatenate([head.weight.grad.numpy().ravel(), head.bias.grad.numpy().ravel()])
    assert_gradient(bc_grad[encoder:], theirs_head, "imitator head gradient")
    # And the engine's Q encoder gradient alone is not d3rlpy's: the BC part is a real share of it.
    assert np.max(np.abs(bc_grad[:encoder])) > 1e-3 * np.max(np.abs(q_grad[:encoder]))
