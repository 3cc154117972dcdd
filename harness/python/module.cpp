// The CPython extension module `maorl._core` (docs/python.md): the engine's
// GridWorld, dataset generator, aligner and run commands from Python.
//
// This is the only translation unit built with exceptions. Engine calls
// return a Status; a failed one becomes a Python exception carrying the
// engine's one-line message (ValueError for bad arguments and data, OSError
// for the file system). Nothing here re-implements engine behaviour: the
// environment is env/gridworld.h, the dataset env/dataset.h, alignment
// align_rows (harness/cli/cmd_align.h) and runs the functions cmd_run.cpp's
// commands are built on, so the numbers equal the binary's.
#include <pybind11/eval.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <atomic>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "core/determinism.h"
#include "core/snapshot.h"
#include "env/dataset.h"
#include "env/gridworld.h"
#include "env/layout.h"
#include "harness/cli/cmd_align.h"
#include "harness/cli/cmd_run.h"
#include "harness/engine/engine.h"
#include "harness/engine/run_config.h"
#include "models/mlp.h"
#include "models/offline_baselines.h"

namespace py = pybind11;
using namespace maorl;

namespace {

// The helpers' namespace (a dict), kept for the process's life: never
// destroyed, so nothing is released after the interpreter has finalised.
py::object& helpers_object() {
  static py::object* helpers = new py::object();
  return *helpers;
}
#define g_helpers helpers_object()

// ---- errors ---------------------------------------------------------------------

// File-system failures (the engine's messages say "cannot open ...: <errno
// text>" and the like) are OSError; everything else is bad data or a bad
// argument: ValueError.
bool is_file_system_error(const char* message) {
  static const char* const kMarkers[] = {"cannot open",   "cannot read",  "cannot create", "cannot write",
                                         "cannot sync",   "cannot move",  "cannot append", "cannot stat",
                                         "cannot remove", "cannot make",  "is not a regular file",
                                         "No such file",  "Permission denied", "No space left", "has no snapshots folder",
                                         "holds no snapshots", "already holds a run", "already exists"};
  for (const char* marker : kMarkers) {
    if (std::strstr(message, marker) != nullptr) return true;
  }
  return false;
}

[[noreturn]] void raise_status(const Status& status) {
  const char* message = status.message();
  PyObject* type = PyExc_ValueError;
  if (is_file_system_error(message)) {
    type = std::strstr(message, "already holds a run") != nullptr || std::strstr(message, "already exists") != nullptr
               ? PyExc_FileExistsError
           : std::strstr(message, "No such file") != nullptr ? PyExc_FileNotFoundError
                                                             : PyExc_OSError;
  }
  // An unknown layout is both a bad argument and a missing map file.
  if (std::strstr(message, "map file") != nullptr && std::strstr(message, "No such file") != nullptr) {
    PyErr_SetString(helpers_object().cast<py::dict>()["LayoutError"].ptr(), message);
    throw py::error_already_set();
  }
  PyErr_SetString(type, message);
  throw py::error_already_set();
}

void check(const Status& status) {
  if (!status.is_ok()) raise_status(status);
}

[[noreturn]] void raise_value_error(const std::string& message) { throw py::value_error(message); }

// A number argument given as a Python object; anything that is not a real
// number is a ValueError naming the argument (not pybind11's RuntimeError).
double as_double(const py::handle& value, const char* name) {
  const double v = PyFloat_AsDouble(value.ptr());
  if (v == -1.0 && PyErr_Occurred()) {
    PyErr_Clear();
    raise_value_error(std::string(name) + " must be a number, got " + py::repr(value).cast<std::string>());
  }
  return v;
}

int64_t as_int(const py::handle& value, const char* name) {
  const py::object index = py::reinterpret_steal<py::object>(PyNumber_Index(value.ptr()));
  if (!index) {
    PyErr_Clear();
    raise_value_error(std::string(name) + " must be an integer, got " + py::repr(value).cast<std::string>());
  }
  int overflow = 0;
  const long long v = PyLong_AsLongLongAndOverflow(index.ptr(), &overflow);
  if (overflow != 0) raise_value_error(std::string(name) + " is out of range");
  return (int64_t)v;
}

std::string path_text(const py::object& path) { return py::str(py::module_::import("os").attr("fspath")(path)); }

// ---- zero-copy arrays --------------------------------------------------------------

// An array over memory owned by `owner` (a capsule), which it keeps alive.
template <typename T>
py::array view_array(const T* data, std::vector<py::ssize_t> shape, const py::object& owner, bool writeable,
                     const char* dtype_name = nullptr) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = (py::ssize_t)sizeof(T);
  for (size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  const py::dtype dtype = dtype_name != nullptr ? py::dtype(dtype_name) : py::dtype::of<T>();
  py::array array(dtype, shape, strides, data, owner);
  if (!writeable) py::detail::array_proxy(array.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return array;
}

// ---- the Python helpers (spaces, the gymnasium subclass, read_metrics) ---------------
const char* const kHelpers =
#include "helpers_py.inc"
    ;



// ---- GridWorld -------------------------------------------------------------------------

struct PyGridWorld {
  GridWorldConfig cfg;
  Arena arena;
  GridWorldState state;
  std::string layout_name;
  bool episode_running = false;
  bool seeded = false;
  int64_t episodes = 0;
  py::object action_space;
  py::object observation_space;
};

const char* reason_text(TerminalReason reason) { return terminal_reason_name(reason); }

void load_env_config(const std::string& layout, const std::string& reward_mode, const py::object& step_penalty,
                     double wall_penalty, int64_t max_steps, GridWorldConfig* cfg) {
  check(load_layout(layout.c_str(), &cfg->layout));
  if (reward_mode != "small" && reward_mode != "large") {
    raise_value_error("reward_mode must be 'small' or 'large', got '" + reward_mode + "'");
  }
  cfg->reward = default_reward_config(cfg->layout.name, reward_mode == "large");
  if (!step_penalty.is_none()) {
    const double value = as_double(step_penalty, "step_penalty");
    if (!(value >= -100.0 && value <= 100.0)) raise_value_error("step_penalty must be in [-100, 100]");
    cfg->reward.step_penalty = value;
  }
  if (!(wall_penalty >= -100.0 && wall_penalty <= 100.0)) raise_value_error("wall_penalty must be in [-100, 100]");
  cfg->reward.wall_penalty = wall_penalty;
  if (max_steps < 1 || max_steps > 1000000) raise_value_error("max_steps must be an integer in [1, 1000000]");
  cfg->max_steps = (int32_t)max_steps;
}

py::array_t<float> make_obs(int32_t x, int32_t y, int32_t dir) {
  py::array_t<float> obs(3);
  state_vector(x, y, dir, obs.mutable_data());
  return obs;
}

py::tuple pose_tuple(const PyGridWorld& env) { return py::make_tuple(*env.state.x, *env.state.y, *env.state.dir); }

py::dict reset_info(const PyGridWorld& env) {
  py::dict info;
  info["pose"] = pose_tuple(env);
  info["reason"] = "none";
  info["episode"] = *env.state.episode_index;
  return info;
}

std::unique_ptr<PyGridWorld> make_gridworld(const py::object& layout, const std::string& reward_mode,
                                            const py::object& step_penalty, double wall_penalty, int64_t max_steps,
                                            const py::object& render_mode) {
  auto env = std::make_unique<PyGridWorld>();
  env->layout_name = path_text(layout);
  if (!render_mode.is_none() && py::str(render_mode).cast<std::string>() != "ansi") {
    raise_value_error("render_mode must be None or 'ansi', got '" + py::str(render_mode).cast<std::string>() + "'");
  }
  load_env_config(env->layout_name, reward_mode, step_penalty, wall_penalty, max_steps, &env->cfg);
  check(env->arena.init("python GridWorld", GridWorldState::plan_bytes(env->cfg)));
  check(env->state.allocate(env->arena, env->cfg));
  MAORL_ASSERT(env->arena.peak_is_budget());
  const py::dict& helpers = g_helpers.cast<py::dict>();
  env->action_space = helpers["Discrete"](kNumActions);
  py::array_t<float> low(3), high(3);
  low.mutable_data()[0] = -10.0f, low.mutable_data()[1] = -10.0f, low.mutable_data()[2] = -1.0f;
  high.mutable_data()[0] = 10.0f, high.mutable_data()[1] = 10.0f, high.mutable_data()[2] = 2.0f;
  env->observation_space = helpers["Box"](low, high, py::make_tuple(3), py::dtype::of<float>());
  return env;
}

py::tuple gridworld_reset_py(PyGridWorld& env, const py::object& seed, const py::object& options) {
  if (!seed.is_none()) {
    const py::object value = py::reinterpret_steal<py::object>(PyNumber_Index(seed.ptr()));
    if (!value) {
      PyErr_Clear();
      raise_value_error("seed must be a non-negative integer, got " + py::repr(seed).cast<std::string>());
    }
    if (PyObject_RichCompareBool(value.ptr(), py::int_(0).ptr(), Py_LT) == 1) {
      raise_value_error("seed must be a non-negative integer");
    }
    const uint64_t s = PyLong_AsUnsignedLongLongMask(value.ptr());  // the engine's seeds are 64-bit
    gridworld_seed(env.state, s, "env.train");
    env.seeded = true;
  } else if (!env.seeded) {
    std::random_device device;
    gridworld_seed(env.state, ((uint64_t)device() << 32) ^ device(), "env.train");
    env.seeded = true;
  }
  py::object pose = py::none();
  if (!options.is_none()) {
    if (!py::isinstance<py::dict>(options)) raise_value_error("options must be a dict or None");
    const py::dict opts = options.cast<py::dict>();
    for (auto item : opts) {
      const std::string key = py::str(item.first);
      if (key != "pose") raise_value_error("unknown reset option '" + key + "' (known: 'pose')");
    }
    if (opts.contains("pose")) pose = opts["pose"];
  }
  float obs[kStateDim];
  if (pose.is_none()) {
    gridworld_reset(env.cfg, env.state, obs);
  } else {
    if (!py::isinstance<py::sequence>(pose) || py::isinstance<py::str>(pose) || py::len(pose) != 3) {
      raise_value_error("options['pose'] must be (x, y, dir), got " + py::repr(pose).cast<std::string>());
    }
    const py::sequence p = pose.cast<py::sequence>();
    const int64_t x = as_int(p[0], "options['pose'] x"), y = as_int(p[1], "options['pose'] y"),
                  dir = as_int(p[2], "options['pose'] dir");
    if (x < 0 || x >= kGridSize || y < 0 || y >= kGridSize || dir < 0 || dir >= kNumDirections) {
      raise_value_error("options['pose'] (" + std::to_string(x) + ", " + std::to_string(y) + ", " + std::to_string(dir) +
                        ") is off the grid: x and y in 0..20, dir in 0..3");
    }
    if (env.cfg.layout.at((int32_t)x, (int32_t)y) != Cell::Floor) {
      raise_value_error("options['pose'] (" + std::to_string(x) + ", " + std::to_string(y) +
                        ") is not a floor cell (episodes start on floor; wall, lava and goal cannot be start poses)");
    }
    *env.state.x = (int32_t)x;
    *env.state.y = (int32_t)y;
    *env.state.dir = (int32_t)dir;
    *env.state.step_in_episode = 0;
    *env.state.episode_index += 1;
  }
  env.episode_running = true;
  return py::make_tuple(make_obs(*env.state.x, *env.state.y, *env.state.dir), reset_info(env));
}

// The hot path: plain C API for the result so a step stays near a microsecond.
PyObject* g_key_pose = nullptr;
PyObject* g_key_reason = nullptr;
PyObject* g_reason_names[5] = {nullptr, nullptr, nullptr, nullptr, nullptr};

py::object gridworld_step_py(PyGridWorld& env, const py::object& action_object) {
  const long action = PyLong_AsLong(action_object.ptr());
  if (action == -1 && PyErr_Occurred()) {
    PyErr_Clear();
    // numpy integers and other __index__ types
    const py::object index = py::reinterpret_steal<py::object>(PyNumber_Index(action_object.ptr()));
    if (!index) {
      PyErr_Clear();
      raise_value_error("action must be an integer 0, 1 or 2");
    }
    return gridworld_step_py(env, index);
  }
  if (action < 0 || action >= kNumActions) {
    raise_value_error("action " + std::to_string(action) + " is not 0 (rotate left), 1 (rotate right) or 2 (forward)");
  }
  if (!env.episode_running) {
    throw py::value_error("the episode has ended (or never started): call reset() before step()");
  }
  const StepResult r = gridworld_step(env.cfg, env.state, (int32_t)action);
  env.episode_running = !(r.terminal || r.truncated);
  py::array_t<float> obs(3);
  std::memcpy(obs.mutable_data(), r.obs, sizeof(r.obs));
  PyObject* info = PyDict_New();
  PyObject* pose = Py_BuildValue("(iii)", *env.state.x, *env.state.y, *env.state.dir);
  PyDict_SetItem(info, g_key_pose, pose);
  Py_DECREF(pose);
  PyDict_SetItem(info, g_key_reason, g_reason_names[(int)r.reason]);
  PyObject* result = PyTuple_New(5);
  PyTuple_SET_ITEM(result, 0, obs.release().ptr());
  PyTuple_SET_ITEM(result, 1, PyFloat_FromDouble((double)r.reward));
  PyObject* terminated = r.terminal ? Py_True : Py_False;
  PyObject* truncated = r.truncated ? Py_True : Py_False;
  Py_INCREF(terminated);
  Py_INCREF(truncated);
  PyTuple_SET_ITEM(result, 2, terminated);
  PyTuple_SET_ITEM(result, 3, truncated);
  PyTuple_SET_ITEM(result, 4, info);
  return py::reinterpret_steal<py::object>(result);
}

std::string gridworld_render(const PyGridWorld& env) {
  char text[kLayoutTextCapacity];
  format_layout(env.cfg.layout, text, sizeof(text));
  if (env.seeded && *env.state.episode_index >= 0) {
    static const char kArrows[4] = {'>', 'v', '<', '^'};
    text[*env.state.y * (kGridSize + 1) + *env.state.x] = kArrows[*env.state.dir & 3];
  }
  return text;
}

// ---- dataset -----------------------------------------------------------------------------

struct OwnedDataset {
  Arena arena;
  Dataset data;
};

py::dict dataset_py(const py::object& layout, int n_step, bool include_lava_actions, bool exclude_lava_neighbours,
                    bool deduplicate, double gamma, const std::string& reward_mode, const py::object& step_penalty,
                    double wall_penalty) {
  GridWorldConfig env;
  load_env_config(path_text(layout), reward_mode, step_penalty, wall_penalty, kEpisodeStepsMax, &env);
  DatasetConfig cfg;
  if (n_step < 1 || n_step > kDatasetStepsMax) {
    raise_value_error("n_step is " + std::to_string(n_step) + ", but it must be between 1 and " + std::to_string(kDatasetStepsMax));
  }
  if (!(gamma > 0.0 && gamma <= 1.0)) raise_value_error("gamma must be in (0, 1]");
  cfg.n_step = n_step;
  cfg.include_lava_actions = include_lava_actions;
  cfg.exclude_lava_neighbours = exclude_lava_neighbours;
  cfg.deduplicate = deduplicate;
  cfg.gamma = gamma;
  auto owned = std::make_unique<OwnedDataset>();
  Status status = owned->arena.init("offline dataset", dataset_plan_bytes(env.layout, cfg));
  if (status.is_ok()) {
    py::gil_scoped_release release;
    status = generate_dataset(env, cfg, owned->arena, &owned->data);
  }
  check(status);
  const Dataset& d = owned->data;
  OwnedDataset* raw = owned.release();
  const py::capsule owner(raw, [](void* p) { delete static_cast<OwnedDataset*>(p); });
  const py::ssize_t m = (py::ssize_t)d.count;
  py::dict out;
  out["s"] = view_array(d.state, {m, 3}, owner, true);
  out["a"] = view_array(d.action, {m}, owner, true);
  out["r"] = view_array(d.reward, {m}, owner, true);
  out["ns"] = view_array(d.next_state, {m, 3}, owner, true);
  out["done"] = view_array(d.done, {m}, owner, true, "bool");  // 0/1 bytes: a valid numpy bool view
  out["steps"] = view_array(d.steps, {m}, owner, true);
  return out;
}

// ---- align ---------------------------------------------------------------------------------

// (N, 7) float32 C-contiguous rows from an array or a dataset dict.
py::array_t<float, py::array::c_style | py::array::forcecast> transition_rows(const py::object& value, const char* what) {
  py::object source = value;
  if (py::isinstance<py::dict>(value)) {
    const py::dict d = value.cast<py::dict>();
    if (!d.contains("s") || !d.contains("a") || !d.contains("ns")) {
      raise_value_error(std::string(what) + ": a dict must hold 's', 'a' and 'ns' (as maorl.dataset returns)");
    }
    source = g_helpers.cast<py::dict>()["transition_rows"](d);
  }
  py::array array = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(source));
  const char kind = array.dtype().kind();
  if (kind != 'f') {
    raise_value_error(std::string(what) + " must be a float array (float32 or float64) of transition rows, got dtype " +
                      py::str(array.dtype()).cast<std::string>());
  }
  if (array.ndim() != 2 || array.shape(1) != kTransitionWidth) {
    std::string shape = "(";
    // Appended piece by piece: GCC 12's -Wstringop-overflow misreads `const char* + std::string` here under LTO.
    for (py::ssize_t i = 0; i < array.ndim(); ++i) {
      if (i > 0) shape += ", ";
      shape += std::to_string(array.shape(i));
    }
    shape += array.ndim() == 1 ? ",)" : ")";
    raise_value_error(std::string(what) + " must have shape (N, 7): rows [s0, s1, s2, a, ns0, ns1, ns2]; got " + shape);
  }
  if (array.shape(0) == 0) raise_value_error(std::string(what) + " holds no rows; at least one transition is needed");
  auto rows = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(array);
  if (!rows) raise_value_error(std::string(what) + " could not be converted to float32 rows");
  return rows;
}

py::tuple align_py(const py::object& dataset, const py::object& rollout, double lengthscale, double truncate, int64_t iterations,
                   const py::object& capacity_sum, const py::object& rollout_weights, const std::string& optimizer,
                   double tolerance) {
  const auto y = transition_rows(dataset, "dataset");
  const auto x = transition_rows(rollout, "rollout");
  if (iterations < 1 || iterations > 1000000) raise_value_error("iterations must be an integer in [1, 1000000]");
  py::array_t<double, py::array::c_style | py::array::forcecast> weights;
  AlignRowsRequest request;
  request.dataset_rows = y.data();
  request.dataset_count = y.shape(0);
  request.rollout_rows = x.data();
  request.rollout_count = x.shape(0);
  request.lengthscale = lengthscale;
  request.truncation = truncate;
  request.iterations = (int32_t)iterations;
  request.optimizer = optimizer.c_str();
  request.tolerance = tolerance;
  if (!capacity_sum.is_none()) {
    request.capacity_sum = as_double(capacity_sum, "capacity_sum");
  }
  if (!rollout_weights.is_none()) {
    py::array w = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(rollout_weights));
    if (w.dtype().kind() != 'f' && w.dtype().kind() != 'i' && w.dtype().kind() != 'u') {
      raise_value_error("rollout_weights must be a numeric array");
    }
    if (w.ndim() != 1 || w.shape(0) != x.shape(0)) {
      raise_value_error("rollout_weights must have shape (" + std::to_string(x.shape(0)) + ",), one weight per rollout row");
    }
    weights = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(w);
    if (!weights) raise_value_error("rollout_weights could not be converted to float64");
    request.rollout_weights = weights.data();
  }
  py::array_t<double> priorities(y.shape(0));
  double* out = priorities.mutable_data();
  AlignRowsResult result;
  Status status;
  {
    py::gil_scoped_release release;
    status = align_rows(request, out, &result);
  }
  check(status);
  py::dict info;
  info["mmd_before"] = result.mmd_before;
  info["mmd_after"] = result.mmd_after;
  info["iterations"] = result.iterations_run;
  info["nonzero_priorities"] = result.nonzero_priorities;
  info["capacity_sum"] = result.capacity_sum;
  return py::make_tuple(priorities, info);
}

// ---- the offline baselines' losses (models/offline_baselines.h) ------------------------------

// Float32 C-contiguous arrays as the engine reads them (one conversion unless
// the argument already is one).
using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

std::string shape_text(const py::array& array) {
  std::string shape = "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) {
    if (i > 0) shape += ", ";
    shape += std::to_string(array.shape(i));
  }
  shape += array.ndim() == 1 ? ",)" : ")";
  return shape;
}

// A float array of the given shape (a -1 entry matches any length); a
// non-float dtype, another shape or a non-finite value is a ValueError naming
// the argument, since a NaN would only come back as a NaN loss.
FloatArray float_argument(const py::object& value, const char* name, const std::vector<py::ssize_t>& shape) {
  py::array array = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(value));
  if (array.dtype().kind() != 'f') {
    raise_value_error(std::string(name) + " must be a float array (float32 or float64), got dtype " +
                      py::str(array.dtype()).cast<std::string>());
  }
  bool matches = array.ndim() == (py::ssize_t)shape.size();
  for (size_t i = 0; matches && i < shape.size(); ++i) matches = shape[i] < 0 || array.shape((py::ssize_t)i) == shape[i];
  if (!matches) {
    std::string expected = "(";
    for (size_t i = 0; i < shape.size(); ++i) {
      if (i > 0) expected += ", ";
      expected += shape[i] < 0 ? std::string("N") : std::to_string(shape[i]);
    }
    expected += shape.size() == 1 ? ",)" : ")";
    raise_value_error(std::string(name) + " must have shape " + expected + ", got " + shape_text(array));
  }
  FloatArray out = FloatArray::ensure(array);
  if (!out) raise_value_error(std::string(name) + " could not be converted to float32");
  const float* data = out.data();
  for (py::ssize_t i = 0; i < out.size(); ++i) {
    if (!std::isfinite(data[i])) raise_value_error(std::string(name) + " holds a non-finite value at flat index " + std::to_string(i));
  }
  return out;
}

// The network of `hidden` (one width or a sequence of up to four) between
// `inputs` and `actions`, checked by the engine's mlp_validate.
MlpConfig mlp_config_argument(const py::object& hidden, int64_t inputs, int64_t actions, const char* name) {
  std::vector<int64_t> widths;
  if (PyIndex_Check(hidden.ptr())) {
    widths.push_back(as_int(hidden, name));
  } else if (py::isinstance<py::sequence>(hidden) && !py::isinstance<py::str>(hidden)) {
    for (const py::handle item : hidden.cast<py::sequence>()) widths.push_back(as_int(item, name));
  } else {
    raise_value_error(std::string(name) + " must be an integer or a sequence of integers, got " + py::repr(hidden).cast<std::string>());
  }
  if (widths.empty() || widths.size() > (size_t)kMlpMaxHiddenLayers) {
    raise_value_error(std::string(name) + " must give 1 to " + std::to_string(kMlpMaxHiddenLayers) + " hidden widths");
  }
  // Widths beyond this only make an arena too large to be useful here.
  constexpr int64_t kMaxWidth = 4096;
  auto in_range = [&](int64_t v, const std::string& what) {
    if (v < 1 || v > kMaxWidth) raise_value_error(what + " is " + std::to_string(v) + "; it must be in [1, " + std::to_string(kMaxWidth) + "]");
  };
  in_range(inputs, "the input width");
  in_range(actions, "actions");
  MlpConfig cfg;
  cfg.input = (int32_t)inputs;
  cfg.output = (int32_t)actions;
  cfg.hidden_layers = (int32_t)widths.size();
  for (int32_t l = 0; l < kMlpMaxHiddenLayers; ++l) cfg.hidden[l] = 0;
  for (size_t l = 0; l < widths.size(); ++l) {
    in_range(widths[l], std::string(name) + "[" + std::to_string(l) + "]");
    cfg.hidden[l] = (int32_t)widths[l];
  }
  check(mlp_validate(cfg));
  return cfg;
}

FloatArray params_argument(const py::object& value, const char* name, const MlpConfig& net) {
  return float_argument(value, name, {(py::ssize_t)mlp_param_count(net)});
}

// A minibatch of n-step rows as DqnBatch reads them, converted once and kept
// alive with the view.
struct BatchArguments {
  FloatArray state, reward, next_state, discount;
  py::array_t<int32_t> action;
  py::array_t<uint8_t> done;
  DqnBatch view;
};

constexpr int64_t kMaxBatchRows = 1 << 20;

py::array_t<int32_t> action_argument(const py::object& value, const char* name, py::ssize_t rows, int64_t actions) {
  py::array array = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(value));
  if (array.dtype().kind() != 'i' && array.dtype().kind() != 'u') {
    raise_value_error(std::string(name) + " must be an integer array, got dtype " + py::str(array.dtype()).cast<std::string>());
  }
  if (array.ndim() != 1 || array.shape(0) != rows) {
    raise_value_error(std::string(name) + " must have shape (" + std::to_string(rows) + ",), got " + shape_text(array));
  }
  py::array_t<int64_t> wide = py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(array);
  py::array_t<int32_t> out(rows);
  for (py::ssize_t i = 0; i < rows; ++i) {
    const int64_t a = wide.data()[i];
    // The engine asserts on an action outside the network's outputs.
    if (a < 0 || a >= actions) {
      raise_value_error(std::string(name) + "[" + std::to_string(i) + "] is " + std::to_string(a) + "; actions are 0.." +
                        std::to_string(actions - 1));
    }
    out.mutable_data()[i] = (int32_t)a;
  }
  return out;
}

BatchArguments batch_arguments(const py::object& state, const py::object& action, const py::object& reward,
                               const py::object& next_state, const py::object& done, const py::object& discount,
                               const MlpConfig& net) {
  BatchArguments b;
  b.state = float_argument(state, "state", {-1, net.input});
  const py::ssize_t rows = b.state.shape(0);
  if (rows < 1 || rows > kMaxBatchRows) {
    raise_value_error("the batch has " + std::to_string(rows) + " rows; it must have 1 to " + std::to_string(kMaxBatchRows));
  }
  b.action = action_argument(action, "action", rows, net.output);
  b.reward = float_argument(reward, "reward", {rows});
  b.next_state = float_argument(next_state, "next_state", {rows, net.input});
  b.discount = float_argument(discount, "discount", {rows});
  py::array d = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(done));
  const char kind = d.dtype().kind();
  if ((kind != 'b' && kind != 'i' && kind != 'u') || d.ndim() != 1 || d.shape(0) != rows) {
    raise_value_error("done must be a bool or integer array of shape (" + std::to_string(rows) + ",), got dtype " +
                      py::str(d.dtype()).cast<std::string>() + " and shape " + shape_text(d));
  }
  py::array_t<int64_t> wide = py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(d);
  b.done = py::array_t<uint8_t>(rows);
  for (py::ssize_t i = 0; i < rows; ++i) b.done.mutable_data()[i] = wide.data()[i] != 0 ? 1 : 0;
  b.view = DqnBatch{b.state.data(), b.action.data(), b.reward.data(), b.next_state.data(),
                    b.done.data(),  b.discount.data(), (int32_t)rows};
  return b;
}

// The Double DQN's state and workspace for one call, sized for the batch:
// the online network holds `params`, the target network `target_params`
// (the online weights when None, as right after a target sync).
struct QCall {
  DqnConfig cfg;
  Arena arena;
  DqnState state;
  DqnWorkspace workspace;
};

std::unique_ptr<QCall> q_call(const MlpConfig& net, int32_t batch, const FloatArray& params, const py::object& target_params,
                              int64_t extra_bytes = 0) {
  auto call = std::make_unique<QCall>();
  call->cfg.net = net;
  call->cfg.batch_size = batch;
  check(dqn_validate(call->cfg));
  check(call->arena.init("python baselines",
                         DqnState::plan_bytes(call->cfg) + dqn_workspace_bytes(call->cfg) + extra_bytes + 8 * kArenaAlignment));
  check(call->state.allocate(call->arena, call->cfg));
  check(dqn_workspace_init(call->cfg, call->arena, &call->workspace));
  const int64_t count = mlp_param_count(net);
  std::memcpy(call->state.online, params.data(), sizeof(float) * (size_t)count);
  if (target_params.is_none()) {
    std::memcpy(call->state.target, params.data(), sizeof(float) * (size_t)count);
  } else {
    const FloatArray target = params_argument(target_params, "target_params", net);
    std::memcpy(call->state.target, target.data(), sizeof(float) * (size_t)count);
  }
  return call;
}

// The behaviour-cloning network of BCQ for one call, in the same arena layout as the engine's.
struct BcCall {
  BcConfig cfg;
  BcState state;
  BcWorkspace workspace;
};

BcConfig bc_config(const MlpConfig& net, int32_t batch, double beta) {
  BcConfig cfg;
  cfg.net = net;
  cfg.batch_size = batch;
  cfg.beta = (float)beta;
  check(bc_validate(cfg));
  return cfg;
}

void bc_call_init(BcCall* call, Arena& arena, const FloatArray& params) {
  check(call->state.allocate(arena, call->cfg));
  check(bc_workspace_init(call->cfg, arena, &call->workspace));
  std::memcpy(call->state.params, params.data(), sizeof(float) * (size_t)mlp_param_count(call->cfg.net));
}

py::array_t<float> float_vector(const float* data, int64_t count) {
  py::array_t<float> out((py::ssize_t)count);
  std::memcpy(out.mutable_data(), data, sizeof(float) * (size_t)count);
  return out;
}

py::list mlp_layout_py(const py::object& hidden, int64_t inputs, int64_t actions) {
  const MlpConfig net = mlp_config_argument(hidden, inputs, actions, "hidden");
  py::list layout;
  for (int32_t l = 0; l < mlp_layer_count(net); ++l) {
    const int32_t in = mlp_layer_in(net, l), out = mlp_layer_out(net, l);
    layout.append(py::make_tuple("W" + std::to_string(l), mlp_weight_offset(net, l), py::make_tuple(out, in)));
    layout.append(py::make_tuple("b" + std::to_string(l), mlp_bias_offset(net, l), py::make_tuple(out)));
  }
  return layout;
}

py::array_t<float> mlp_forward_py(const py::object& params_object, const py::object& inputs_object, const py::object& hidden,
                                  int64_t actions) {
  const py::array probe = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(inputs_object));
  const int64_t width = probe.ndim() == 2 ? (int64_t)probe.shape(1) : 3;
  const MlpConfig net = mlp_config_argument(hidden, width, actions, "hidden");
  const FloatArray params = params_argument(params_object, "params", net);
  const FloatArray inputs = float_argument(inputs_object, "inputs", {-1, net.input});
  const py::ssize_t rows = inputs.shape(0);
  if (rows < 1 || rows > kMaxBatchRows) {
    raise_value_error("inputs has " + std::to_string(rows) + " rows; it must have 1 to " + std::to_string(kMaxBatchRows));
  }
  Arena arena;
  check(arena.init("python mlp_forward", mlp_workspace_bytes(net, (int32_t)rows) + 8 * kArenaAlignment));
  MlpWorkspace workspace;
  check(mlp_workspace_init(net, (int32_t)rows, arena, &workspace));
  py::array_t<float> out({rows, (py::ssize_t)net.output});
  mlp_forward(net, params.data(), inputs.data(), (int32_t)rows, workspace, out.mutable_data());
  return out;
}

int64_t batch_width(const py::object& state) {
  const py::array probe = py::reinterpret_borrow<py::array>(py::module_::import("numpy").attr("asarray")(state));
  return probe.ndim() == 2 ? (int64_t)probe.shape(1) : 3;
}

py::array_t<float> dqn_targets_py(const py::object& params_object, const py::object& state, const py::object& action,
                                  const py::object& reward, const py::object& next_state, const py::object& done,
                                  const py::object& discount, const py::object& target_params, const py::object& hidden,
                                  int64_t actions) {
  const MlpConfig net = mlp_config_argument(hidden, batch_width(state), actions, "hidden");
  const FloatArray params = params_argument(params_object, "params", net);
  const BatchArguments batch = batch_arguments(state, action, reward, next_state, done, discount, net);
  auto call = q_call(net, batch.view.size, params, target_params);
  py::array_t<float> targets(batch.view.size);
  dqn_targets(call->cfg, call->state, call->workspace, batch.view, targets.mutable_data());
  return targets;
}

py::tuple cql_loss_py(const py::object& params_object, const py::object& state, const py::object& action,
                      const py::object& reward, const py::object& next_state, const py::object& done,
                      const py::object& discount, const py::object& target_params, double alpha, const py::object& hidden,
                      int64_t actions, const py::object& row_weight) {
  const MlpConfig net = mlp_config_argument(hidden, batch_width(state), actions, "hidden");
  const FloatArray params = params_argument(params_object, "params", net);
  const BatchArguments batch = batch_arguments(state, action, reward, next_state, done, discount, net);
  if (!(alpha >= 0.0 && alpha <= 1e6)) raise_value_error("alpha must be in [0, 1e6] (cql.alpha's range)");
  FloatArray weights;
  if (!row_weight.is_none()) weights = float_argument(row_weight, "row_weight", {(py::ssize_t)batch.view.size});
  auto call = q_call(net, batch.view.size, params, target_params);
  CqlStepParts parts{};
  const float loss = cql_loss_gradient(call->cfg, (float)alpha, call->state, call->workspace, batch.view, call->workspace.grads,
                                       &parts, row_weight.is_none() ? nullptr : weights.data());
  return py::make_tuple(loss, parts.squared_error, parts.regulariser, float_vector(call->workspace.grads, mlp_param_count(net)));
}

double threshold_argument(double threshold) {
  if (!(threshold >= 0.0 && threshold <= 0.99)) raise_value_error("threshold must be in [0, 0.99] (bcq.threshold's range)");
  return threshold;
}

py::array_t<int32_t> bcq_actions_py(const py::object& q_object, const py::object& logits_object, double threshold) {
  const FloatArray q = float_argument(q_object, "q", {-1, -1});
  const FloatArray logits = float_argument(logits_object, "logits", {q.shape(0), q.shape(1)});
  const py::ssize_t rows = q.shape(0), actions = q.shape(1);
  if (actions < 1) raise_value_error("q must have at least one action column");
  const float log_threshold = bcq_log_threshold(threshold_argument(threshold));
  py::array_t<int32_t> out(rows);
  for (py::ssize_t i = 0; i < rows; ++i) {
    out.mutable_data()[i] = bcq_constrained_argmax(q.data() + i * actions, logits.data() + i * actions, (int32_t)actions, log_threshold);
  }
  return out;
}

py::tuple bc_loss_py(const py::object& bc_params_object, const py::object& state_object, const py::object& action_object,
                     double beta, const py::object& hidden, int64_t actions) {
  const MlpConfig net = mlp_config_argument(hidden, batch_width(state_object), actions, "hidden");
  const FloatArray params = params_argument(bc_params_object, "bc_params", net);
  const FloatArray state = float_argument(state_object, "state", {-1, net.input});
  const py::ssize_t rows = state.shape(0);
  if (rows < 1 || rows > kMaxBatchRows) {
    raise_value_error("the batch has " + std::to_string(rows) + " rows; it must have 1 to " + std::to_string(kMaxBatchRows));
  }
  const py::array_t<int32_t> action = action_argument(action_object, "action", rows, net.output);
  BcCall call;
  call.cfg = bc_config(net, (int32_t)rows, beta);
  Arena arena;
  check(arena.init("python bc_loss", BcState::plan_bytes(call.cfg) + bc_workspace_bytes(call.cfg) + 8 * kArenaAlignment));
  bc_call_init(&call, arena, params);
  const float loss = bc_loss_gradient(call.cfg, call.state, call.workspace, state.data(), action.data(), (int32_t)rows,
                                      call.workspace.grads);
  return py::make_tuple(loss, float_vector(call.workspace.grads, mlp_param_count(net)));
}

py::tuple bcq_q_loss_py(const py::object& params_object, const py::object& bc_params_object, const py::object& state,
                        const py::object& action, const py::object& reward, const py::object& next_state,
                        const py::object& done, const py::object& discount, const py::object& target_params,
                        double threshold, const py::object& hidden, const py::object& bc_hidden, int64_t actions) {
  const int64_t width = batch_width(state);
  const MlpConfig net = mlp_config_argument(hidden, width, actions, "hidden");
  const MlpConfig bc_net = mlp_config_argument(bc_hidden, width, actions, "bc_hidden");
  const FloatArray params = params_argument(params_object, "params", net);
  const FloatArray bc_params = params_argument(bc_params_object, "bc_params", bc_net);
  const BatchArguments batch = batch_arguments(state, action, reward, next_state, done, discount, net);
  const float log_threshold = bcq_log_threshold(threshold_argument(threshold));
  BcCall bc;
  bc.cfg = bc_config(bc_net, batch.view.size, 0.5);
  auto call = q_call(net, batch.view.size, params, target_params, BcState::plan_bytes(bc.cfg) + bc_workspace_bytes(bc.cfg));
  bc_call_init(&bc, call->arena, bc_params);
  // The Q half of bcq_train_step, without its clip, Adam step and BC update.
  bcq_targets(call->cfg, call->state, call->workspace, bc.cfg, bc.state, bc.workspace, log_threshold, batch.view,
              call->workspace.targets);
  const float loss = dqn_squared_error_grad_q(call->cfg, call->state, call->workspace, batch.view);
  mlp_backward(net, call->state.online, batch.view.size, call->workspace.train, call->workspace.grad_q, call->workspace.grads);
  return py::make_tuple(loss, float_vector(call->workspace.targets, batch.view.size),
                        float_vector(call->workspace.grads, mlp_param_count(net)));
}

// ---- runs ----------------------------------------------------------------------------------

// The engine's run path keeps some fixed buffers in static storage (the
// resolved configuration text of the snapshot writer), so two runs in one
// process take turns: a second thread's run waits (without the GIL) for the
// first. Separate processes run in parallel.
std::mutex& run_mutex() {
  static std::mutex* mutex = new std::mutex();
  return *mutex;
}

// Polls Python's signal handlers every few steps with the GIL taken back
// briefly; a pending exception (KeyboardInterrupt from Ctrl-C) stops the run.
struct InterruptPoll {
  int64_t calls = 0;
  bool interrupted = false;
  PyObject* type = nullptr;
  PyObject* value = nullptr;
  PyObject* traceback = nullptr;
};

bool poll_interrupt(void* context) noexcept {
  InterruptPoll* poll = static_cast<InterruptPoll*>(context);
  if ((++poll->calls & 63) != 0) return false;
  const PyGILState_STATE gil = PyGILState_Ensure();
  const bool stop = PyErr_CheckSignals() != 0;
  if (stop) {
    PyErr_Fetch(&poll->type, &poll->value, &poll->traceback);
    poll->interrupted = true;
  }
  PyGILState_Release(gil);
  return stop;
}

std::string value_text(const py::handle& value) {
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>() ? "true" : "false";
  if (py::isinstance<py::int_>(value)) return py::str(value);
  if (py::isinstance<py::float_>(value)) return py::repr(value);
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  py::object os = py::module_::import("os");
  if (py::isinstance(value, os.attr("PathLike"))) return path_text(py::reinterpret_borrow<py::object>(value));
  // numpy scalars and the like
  if (PyFloat_Check(value.ptr()) == 0 && PyObject_HasAttrString(value.ptr(), "item")) return value_text(value.attr("item")());
  return py::str(value);
}

const char* const kTables[] = {"run", "env", "dataset", "dqn", "sngp", "align", "nsa"};

// Keyword overrides -> the argv of `maorl run`: env, agent, seed, episodes,
// snapshot_every, rollout_mdp become flags; 'table.key' or 'table_key' (or
// 'table__key') become --set table.key=value; other run.* keys (eval_epsilon,
// heatmap_every) may be given bare.
std::vector<std::string> run_arguments(const py::object& config, const py::kwargs& overrides) {
  std::vector<std::string> args = {"run"};
  if (!config.is_none()) {
    const std::string path = path_text(config);
    struct stat info;
    if (::stat(path.c_str(), &info) != 0) {
      PyErr_SetString(PyExc_FileNotFoundError, ("cannot open configuration '" + path + "': No such file or directory").c_str());
      throw py::error_already_set();
    }
    args.push_back("--config");
    args.push_back(path);
  }
  for (auto item : overrides) {
    const std::string key = py::str(item.first);
    if (item.second.is_none()) continue;
    const std::string value = value_text(item.second);
    static const char* const kFlags[] = {"env", "agent", "seed", "episodes", "snapshot_every", "rollout_mdp"};
    bool flag = false;
    for (const char* f : kFlags) {
      if (key == f) {
        std::string name = "--" + key;
        for (char& c : name) c = c == '_' ? '-' : c;
        args.push_back(name);
        args.push_back(value);
        flag = true;
      }
    }
    if (flag) continue;
    std::string dotted;
    if (key.find('.') != std::string::npos) {
      dotted = key;
    } else if (key.find("__") != std::string::npos) {
      dotted = key.substr(0, key.find("__")) + "." + key.substr(key.find("__") + 2);
    } else {
      const size_t underscore = key.find('_');
      const std::string prefix = underscore == std::string::npos ? key : key.substr(0, underscore);
      bool is_table = false;
      for (const char* t : kTables) is_table = is_table || prefix == t;
      dotted = is_table && underscore != std::string::npos ? prefix + "." + key.substr(underscore + 1) : "run." + key;
    }
    args.push_back("--set");
    args.push_back(dotted + "=" + value);
  }
  return args;
}

py::dict summary_dict(const RunOutcome& outcome) {
  py::object json = py::module_::import("json");
  std::FILE* f = std::fopen((outcome.dir + "/summary.json").c_str(), "rb");
  if (f == nullptr) raise_status(Status::error("cannot read '%s/summary.json'", outcome.dir.c_str()));
  std::string text;
  char chunk[4096];
  size_t n;
  while ((n = std::fread(chunk, 1, sizeof(chunk), f)) > 0) text.append(chunk, n);
  std::fclose(f);
  py::dict summary = json.attr("loads")(text);
  summary["run_dir"] = outcome.dir;
  return summary;
}

py::dict finish_run(const Status& status, InterruptPoll& poll, const RunOutcome& outcome) {
  if (poll.interrupted) {
    PyErr_Restore(poll.type, poll.value, poll.traceback);
    py::error_already_set error;
    // Say where the run stopped and how to continue it.
    const std::string note = "maorl: the run stopped at step boundary; last snapshot: " + outcome.last_snapshot +
                             " (continue with maorl.resume(...))";
    if (PyObject_HasAttrString(error.value().ptr(), "add_note")) error.value().attr("add_note")(note);
    throw error;
  }
  check(status);
  return summary_dict(outcome);
}

py::dict run_py(const py::object& config, const py::object& out, bool progress, const py::kwargs& overrides) {
  const std::vector<std::string> args = run_arguments(config, overrides);
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  RunCommandLine cl;
  check(parse_run_command_line((int)args.size(), argv.data(), "run", &cl));
  const std::string dir = out.is_none() ? std::string() : path_text(out);
  InterruptPoll poll;
  RunControl control;
  control.should_stop = poll_interrupt;
  control.context = &poll;
  control.progress = progress;
  RunOutcome outcome;
  Status status;
  {
    py::gil_scoped_release release;
    const std::lock_guard<std::mutex> lock(run_mutex());
    status = run_to_folder(cl.config, dir, control, &outcome);
  }
  return finish_run(status, poll, outcome);
}

py::dict resume_py(const py::object& snapshot, const py::object& out, bool progress) {
  const std::string path = path_text(snapshot);
  const std::string dir = out.is_none() ? std::string() : path_text(out);
  InterruptPoll poll;
  RunControl control;
  control.should_stop = poll_interrupt;
  control.context = &poll;
  control.progress = progress;
  RunOutcome outcome;
  Status status;
  {
    py::gil_scoped_release release;
    const std::lock_guard<std::mutex> lock(run_mutex());
    status = resume_from_snapshot(path.c_str(), dir, control, &outcome);
  }
  return finish_run(status, poll, outcome);
}

bool verify_py(const py::object& run_dir, bool verbose) {
  const std::string dir = path_text(run_dir);
  std::vector<std::string> lines;
  int verified = 0, mismatches = 0;
  Status status;
  {
    py::gil_scoped_release release;
    const std::lock_guard<std::mutex> lock(run_mutex());
    status = verify_run_folder(dir, nullptr, &lines, &verified, &mismatches);
  }
  if (verbose) {
    py::object print = py::module_::import("builtins").attr("print");
    for (const std::string& line : lines) print(line);
  }
  check(status);
  return mismatches == 0 && verified > 0;
}

std::string config_reference_py() {
  RunConfig config;
  apply_layout_defaults(&config);
  char* buffer = nullptr;
  size_t size = 0;
  std::FILE* f = open_memstream(&buffer, &size);
  if (f == nullptr) throw std::bad_alloc();
  print_config_reference(config, f);
  std::fclose(f);
  std::string text(buffer, size);
  std::free(buffer);
  return text;
}

// ---- snapshots -----------------------------------------------------------------------------

py::dtype dtype_of_tag(uint8_t tag, size_t* element_bytes) {
  switch (tag) {
    case 1: *element_bytes = 4; return py::dtype::of<float>();
    case 2: *element_bytes = 8; return py::dtype::of<double>();
    case 3: *element_bytes = 4; return py::dtype::of<int32_t>();
    case 4: *element_bytes = 8; return py::dtype::of<int64_t>();
    case 5: *element_bytes = 8; return py::dtype::of<uint64_t>();
    case 6: *element_bytes = 1; return py::dtype::of<uint8_t>();
    case 7: *element_bytes = 4; return py::dtype::of<uint32_t>();
    default: *element_bytes = 0; return py::dtype::of<uint8_t>();
  }
}

// Parses a state-table section (field records) into name -> array views;
// false if the payload is not a sequence of field records.
bool section_fields(const SnapshotSectionView& view, const py::object& owner, py::dict* fields) {
  const unsigned char* cursor = view.payload;
  const unsigned char* end = view.payload + view.payload_bytes;
  py::dict parsed;
  while (cursor < end) {
    if (end - cursor < 2) return false;
    uint16_t name_length = 0;
    std::memcpy(&name_length, cursor, 2);
    cursor += 2;
    if ((uint64_t)(end - cursor) < (uint64_t)name_length + 9) return false;
    const std::string name((const char*)cursor, name_length);
    cursor += name_length;
    const uint8_t tag = *cursor++;
    uint64_t count = 0;
    std::memcpy(&count, cursor, 8);
    cursor += 8;
    size_t element = 0;
    const py::dtype dtype = dtype_of_tag(tag, &element);
    if (element == 0 || count > (uint64_t)(end - cursor) / element) return false;
    py::array array(dtype, {(py::ssize_t)count}, {(py::ssize_t)element}, cursor, owner);
    py::detail::array_proxy(array.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
    parsed[py::str(name)] = array;
    cursor += count * element;
  }
  *fields = parsed;
  return true;
}

py::dict read_snapshot_py(const py::object& path_object) {
  const std::string path = path_text(path_object);
  auto reader = std::make_unique<SnapshotReader>();
  Status status;
  {
    py::gil_scoped_release release;
    status = reader->open(path.c_str());
  }
  check(status);
  SnapshotReader* raw = reader.release();
  const py::capsule owner(raw, [](void* p) { delete static_cast<SnapshotReader*>(p); });
  py::dict out;
  out["path"] = path;
  out["state_hash"] = py::int_(raw->state_hash());
  out["step"] = py::int_(raw->step());
  out["config_hash"] = py::int_(raw->config_hash());
  py::list names;
  for (int i = 0; i < raw->section_count(); ++i) {
    const SnapshotSectionView& view = raw->section(i);
    const std::string name = view.name;
    names.append(name);
    if (name == "config" || name == "model_config") {
      out[py::str(name)] = py::str((const char*)view.payload, (size_t)view.payload_bytes);
      continue;
    }
    py::dict fields;
    if (!section_fields(view, owner, &fields)) {
      out[py::str(name)] = py::bytes((const char*)view.payload, (size_t)view.payload_bytes);
      continue;
    }
    for (auto item : fields) out[py::str(name + "." + py::str(item.first).cast<std::string>())] = item.second;
  }
  out["sections"] = names;
  // Named views (reshaped where the shape is known; still zero-copy).
  auto alias = [&](const char* key, const char* source, py::ssize_t width) {
    if (!out.contains(source)) return;
    py::array a = out[source].cast<py::array>();
    if (width > 1 && a.shape(0) % width == 0) a = a.reshape({a.shape(0) / width, width});
    out[key] = a;
  };
  alias("dqn_weights", "DqnState.online", 1);
  alias("dqn_target_weights", "DqnState.target", 1);
  alias("p", "AlignState.priorities", 1);
  alias("replay_s", "ReplayState.state", 3);
  alias("replay_a", "ReplayState.action", 1);
  alias("replay_r", "ReplayState.reward", 1);
  alias("replay_ns", "ReplayState.next_state", 3);
  alias("replay_done", "ReplayState.done", 1);
  alias("replay_size", "ReplayState.size", 1);
  // The SNGP posterior covariance is stored as its lower triangle packed by
  // rows (models/sngp.h): the packed view is zero-copy, the square matrix a
  // copy (the one array read_snapshot builds).
  if (out.contains("SngpDynamics.covariance")) {
    out["sngp_covariance_packed"] = out["SngpDynamics.covariance"];
    out["sngp_covariance"] = g_helpers.cast<py::dict>()["unpack_lower_triangle"](out["SngpDynamics.covariance"]);
  }
  return out;
}

// The Python half of the module (kHelpers: Discrete, Box, the docs, the
// Gymnasium wrapper), and the interned dict keys the step loop reuses.
py::dict init_helpers() {
  py::dict helpers;
  helpers["__builtins__"] = py::module_::import("builtins");
  helpers["__name__"] = "maorl";
  py::exec(kHelpers, helpers);
  g_helpers = helpers;
  g_key_pose = PyUnicode_InternFromString("pose");
  g_key_reason = PyUnicode_InternFromString("reason");
  for (int i = 0; i < 5; ++i) g_reason_names[i] = PyUnicode_InternFromString(reason_text((TerminalReason)i));
  return helpers;
}

// maorl.GridWorld: the Gymnasium-style environment over the engine's GridWorld.
void def_gridworld(py::module_& m, const py::dict& helpers) {
  py::class_<PyGridWorld>(m, "GridWorld", helpers["GRIDWORLD_DOC"].cast<std::string>().c_str())
      .def(py::init(&make_gridworld), py::arg("layout") = "v0", py::kw_only(), py::arg("reward_mode") = "small",
           py::arg("step_penalty") = py::none(), py::arg("wall_penalty") = 0.0, py::arg("max_steps") = (int64_t)kEpisodeStepsMax,
           py::arg("render_mode") = py::none(),
           "GridWorld(layout='v0', *, reward_mode='small', step_penalty=None, wall_penalty=0.0, max_steps=1764, render_mode=None)\n\n"
           "layout: 'v0', 'v1' or the path of a text map (docs/environment.md). step_penalty=None takes the\n"
           "layout's default (-0.005 on v0, 0 otherwise; 0 in large mode).")
      .def("reset", &gridworld_reset_py, py::arg("seed") = py::none(), py::arg("options") = py::none(),
           "reset(seed=None, options=None) -> (observation, info)\n\n"
           "Starts an episode at the layout's start cell with a direction drawn by the engine's generator.\n"
           "seed: re-seeds it as the engine seeds a run's training environment (gridworld_seed(seed, 'env.train')),\n"
           "so reset(seed=s) gives the start of the training episodes of `maorl run --seed s`. Without a seed the\n"
           "generator continues (the first reset seeds from the operating system).\n"
           "options: {'pose': (x, y, dir)} starts from that pose (a floor cell) instead; the generator is not used.\n"
           "info: {'pose': (x, y, dir), 'reason': 'none', 'episode': index}.")
      .def("step", &gridworld_step_py, py::arg("action"),
           "step(action) -> (observation, reward, terminated, truncated, info)\n\n"
           "action: 0 rotate left, 1 rotate right, 2 forward. terminated: arrived on the goal or lava;\n"
           "truncated: max_steps reached. info: {'pose': (x, y, dir), 'reason': 'none'|'goal'|'lava'|'truncated'}.\n"
           "After the episode ends, call reset() (step() raises ValueError otherwise).")
      .def("render", &gridworld_render,
           "render() -> str: the map as text ('#' wall, 'L' lava, 'G' goal, 'S' start, '.' floor), with the agent\n"
           "drawn as '>', 'v', '<' or '^' (east, south, west, north).")
      .def("close", [](PyGridWorld&) {}, "close(): nothing to release (Gymnasium API).")
      .def_readonly("action_space", &PyGridWorld::action_space, "Discrete(3): 0 rotate left, 1 rotate right, 2 forward.")
      .def_readonly("observation_space", &PyGridWorld::observation_space,
                    "Box(low=[-10, -10, -1], high=[10, 10, 2], shape=(3,), float32): [x - 10, y - 10, dir - 1].")
      .def_property_readonly("pose", [](const PyGridWorld& env) { return pose_tuple(env); }, "The current (x, y, dir).")
      .def_property_readonly("layout", [](const PyGridWorld& env) { return std::string(env.cfg.layout.name); },
                             "The layout's name ('v0', 'v1' or the map file's stem).")
      .def_property_readonly("start", [](const PyGridWorld& env) { return py::make_tuple(env.cfg.layout.start_x, env.cfg.layout.start_y); })
      .def_property_readonly("goal", [](const PyGridWorld& env) { return py::make_tuple(env.cfg.layout.goal_x, env.cfg.layout.goal_y); })
      .def_property_readonly("cells", [](const PyGridWorld& env) {
            py::array_t<uint8_t> cells({kGridSize, kGridSize});
            std::memcpy(cells.mutable_data(), env.cfg.layout.cells, kGridCells);
            return cells;
          }, "(21, 21) uint8 array indexed [y, x]: 0 floor, 1 wall, 2 lava, 3 goal.")
      .def_property_readonly("max_steps", [](const PyGridWorld& env) { return env.cfg.max_steps; })
      .def_property_readonly("render_mode", [](const PyGridWorld&) { return std::string("ansi"); })
      .def_property_readonly("metadata", [](const PyGridWorld&) {
            py::dict d;
            d["render_modes"] = py::make_tuple("ansi");
            return d;
          })
      .def_property_readonly("unwrapped", [](py::object self) { return self; })
      .def("__repr__", [](const PyGridWorld& env) { return "<maorl.GridWorld layout='" + std::string(env.cfg.layout.name) + "'>"; });
}

// maorl.dataset and maorl.align: the offline dataset and alignment on rows in memory.
void def_dataset_and_align(py::module_& m) {
  m.def("dataset", &dataset_py, py::arg("layout") = "v0", py::arg("n_step") = 2, py::arg("include_lava_actions") = false,
        py::arg("exclude_lava_neighbours") = false, py::arg("deduplicate") = true, py::arg("gamma") = 0.98,
        py::arg("reward_mode") = "small", py::arg("step_penalty") = py::none(), py::arg("wall_penalty") = 0.0,
        R"doc(dataset(layout='v0', n_step=2, include_lava_actions=False, exclude_lava_neighbours=False,
        deduplicate=True, gamma=0.98, reward_mode='small', step_penalty=None, wall_penalty=0.0) -> dict

The offline dataset, row for row what `maorl dataset export` writes (docs/dataset_format.md):
's' (M, 3) float32, 'a' (M,) int32, 'r' (M,) float32, 'ns' (M, 3) float32, 'done' (M,) bool,
'steps' (M,) int32 (actions executed). The arrays are views of the engine's memory (no copy).)doc");

  m.def("align", &align_py, py::arg("dataset"), py::arg("rollout"), py::arg("lengthscale") = 0.5, py::arg("truncate") = 1e-3,
        py::arg("iterations") = 100, py::arg("capacity_sum") = py::none(), py::arg("rollout_weights") = py::none(),
        py::arg("optimizer") = "pgd", py::arg("tolerance") = 0.0,
        R"doc(align(dataset, rollout, lengthscale=0.5, truncate=1e-3, iterations=100, capacity_sum=None,
      rollout_weights=None, optimizer="pgd", tolerance=0.0) -> (priorities, info)

Gradient alignment of buffer priorities (Eq. 4.2, Algorithm 4), as `maorl align`: `iterations`
PGD steps from uniform priorities C / M minimise the MMD between the dataset weighted by p and
the rollout weighted by rollout_weights (default 1 each), subject to p >= 0 and sum p = C.
dataset, rollout: (N, 7) float arrays of rows [s0, s1, s2, a, ns0, ns1, ns2] (off-lattice
allowed; float64 is rounded to float32 as the engine stores rows), or dicts as maorl.dataset
returns. capacity_sum: C in [1e-6, 1e15] (default: the number of dataset rows).
optimizer: "pgd" (fixed step 1/(2G), Eq. 4.4; the run's default), "adam" (projected Adam, the report's) or "solve"
(FISTA until the relative change of p is below tolerance, at most `iterations` iterations: the
constrained optimum); docs/alignment.md "Optimisers".
Returns priorities (M,) float64 and info {'mmd_before', 'mmd_after' (normalised MMD, Eq. 3.7),
'iterations', 'nonzero_priorities', 'capacity_sum'}.
NaN or infinite values, a wrong shape or a non-float dtype raise ValueError.)doc");
}

// maorl.run, resume, verify and config_reference: the run commands.
void def_runs(py::module_& m) {
  m.def("run", &run_py, py::arg("config") = py::none(), py::kw_only(), py::arg("out") = py::none(), py::arg("progress") = false,
        R"doc(run(config=None, *, out=None, progress=False, **overrides) -> dict

`maorl run`: a fresh run into the folder `out` (default runs/<env>-<agent>-seed<N>; an existing
run folder is refused with FileExistsError). config: a TOML file (docs/configuration.md).
overrides: env, agent, seed, episodes, snapshot_every, rollout_mdp as the flags; any other key as
'table.key' (maorl.run(**{'dqn.lr': 3e-4})), 'table_key' (dqn_lr=3e-4) or a bare run key
(eval_epsilon=0.1). Returns summary.json as a dict plus 'run_dir'.
The engine runs without the GIL. Ctrl-C (KeyboardInterrupt) stops the run after the current step:
a snapshot of that step is written beside the earlier ones (which stay intact), no summary.json;
continue with maorl.resume(snapshot).)doc");

  m.def("resume", &resume_py, py::arg("snapshot"), py::kw_only(), py::arg("out") = py::none(), py::arg("progress") = false,
        R"doc(resume(snapshot, *, out=None, progress=False) -> dict

`maorl resume`: continues the run to its configured end, bit-exactly (in the snapshot's run
folder unless `out` names another). Returns summary.json as a dict plus 'run_dir'. Ctrl-C stops
it as in run().)doc");

  m.def("verify", &verify_py, py::arg("run_dir"), py::arg("verbose") = false,
        R"doc(verify(run_dir, verbose=False) -> bool

`maorl verify`: replays seed -> first snapshot -> ... -> last and compares state hashes. True when
every snapshot matched; verbose prints the binary's per-snapshot lines.)doc");

  m.def("config_reference", &config_reference_py,
        "config_reference() -> str: the Markdown table of every configuration key (type, range, default, meaning),\n"
        "as `maorl config --reference` prints it for v0 defaults.");
}

// maorl.read_snapshot: a snapshot's sections as zero-copy arrays.
void def_snapshots(py::module_& m) {
  m.def("read_snapshot", &read_snapshot_py, py::arg("path"),
        R"doc(read_snapshot(path) -> dict

Reads and validates a snapshot (a corrupt or truncated file raises ValueError with the engine's
message; a missing one FileNotFoundError). Keys: 'state_hash' (int; summary.json's for the final
snapshot), 'step', 'config_hash', 'config' (the resolved TOML text), 'sections', one read-only
array per state field as '<Section>.<field>' (e.g. 'DqnState.online', 'AlignState.priorities',
'SngpDynamics.covariance'), and the named views 'dqn_weights', 'dqn_target_weights', 'p',
'replay_s', 'replay_a', 'replay_r', 'replay_ns', 'replay_done', 'replay_size',
'sngp_covariance_packed' (lower triangle packed by rows) where the run has them. Arrays are views
of the file's bytes (no copy, read-only); they are not always aligned to their element size
(numpy handles that; np.array(x) gives an aligned copy). The one copy: 'sngp_covariance', the
(D, D) symmetric matrix unpacked from the packed triangle.)doc");
}

// maorl.mlp_layout, mlp_forward, dqn_targets, cql_loss, bc_loss, bcq_actions and
// bcq_q_loss: the value learners' pieces on arrays (the d3rlpy parity test's needs).
void def_baselines(py::module_& m) {
  m.def("mlp_layout", &mlp_layout_py, py::arg("hidden") = 32, py::arg("inputs") = 3, py::arg("actions") = 3,
        R"doc(mlp_layout(hidden=32, inputs=3, actions=3) -> list of (name, offset, shape)

The engine's flat parameter layout of an MLP (models/mlp.h), the Q network's and the BC network's:
for each linear layer l, W_l (out x in, row-major: torch.nn.Linear.weight element for element) at
`offset`, then b_l (out). For the default 3-32-3 network: [('W0', 0, (32, 3)), ('b0', 96, (32,)),
('W1', 128, (3, 32)), ('b1', 224, (3,))], 227 floats. Hidden layers apply ReLU, the last is linear.
hidden: one width or a sequence of up to four.)doc");

  m.def("mlp_forward", &mlp_forward_py, py::arg("params"), py::arg("inputs"), py::kw_only(), py::arg("hidden") = 32,
        py::arg("actions") = 3,
        R"doc(mlp_forward(params, inputs, *, hidden=32, actions=3) -> (N, actions) float32

The network's outputs (Q-values of a Q network, logits of a BC network) for inputs (N, 3), by the
engine's mlp_forward. params: the flat float32 parameters in mlp_layout's order.)doc");

  m.def("dqn_targets", &dqn_targets_py, py::arg("params"), py::arg("state"), py::arg("action"), py::arg("reward"),
        py::arg("next_state"), py::arg("done"), py::arg("discount"), py::kw_only(), py::arg("target_params") = py::none(),
        py::arg("hidden") = 32, py::arg("actions") = 3,
        R"doc(dqn_targets(params, state, action, reward, next_state, done, discount, *, target_params=None,
            hidden=32, actions=3) -> (N,) float32

The Double-DQN targets y_i = r_i + discount_i (1 - done_i) Q'(s'_i, argmax_a Q(s'_i, a)) of models/dqn.h:
the online network (params) selects, the target network (target_params; params when None) evaluates.
The batch: state (N, 3), action (N,) integers, reward (N,) the discounted k-step reward, next_state
(N, 3), done (N,) bool, discount (N,) gamma^k per row.)doc");

  m.def("cql_loss", &cql_loss_py, py::arg("params"), py::arg("state"), py::arg("action"), py::arg("reward"),
        py::arg("next_state"), py::arg("done"), py::arg("discount"), py::kw_only(), py::arg("target_params") = py::none(),
        py::arg("alpha") = 1.0, py::arg("hidden") = 32, py::arg("actions") = 3, py::arg("row_weight") = py::none(),
        R"doc(cql_loss(params, state, action, reward, next_state, done, discount, *, target_params=None, alpha=1.0,
         hidden=32, actions=3, row_weight=None) -> (loss, squared_error, regulariser, gradient)

The CQL loss of one minibatch by the engine's cql_loss_gradient (docs/baselines.md "CQL"):
loss = squared_error + alpha * regulariser, squared_error = mean_i (Q(s_i, a_i) - y_i)^2 with the
Double-DQN targets of dqn_targets, regulariser = mean_i w_i [logsumexp_a Q(s_i, a) - Q(s_i, a_i)]
(w_i = row_weight, 1 when None), and gradient = dloss/dparams (float32, mlp_layout's order,
unclipped). The batch arguments are dqn_targets'.)doc");

  m.def("bc_loss", &bc_loss_py, py::arg("bc_params"), py::arg("state"), py::arg("action"), py::kw_only(), py::arg("beta") = 0.5,
        py::arg("hidden") = 32, py::arg("actions") = 3,
        R"doc(bc_loss(bc_params, state, action, *, beta=0.5, hidden=32, actions=3) -> (loss, gradient)

BCQ's behaviour-cloning loss by the engine's bc_loss_gradient (docs/baselines.md "BCQ"):
mean_i [-log softmax(l(s_i))_{a_i}] + beta * mean_{i,a} l_a(s_i)^2, l the BC network's logits, and its
gradient with respect to bc_params (float32, mlp_layout's order, unclipped).)doc");

  m.def("bcq_actions", &bcq_actions_py, py::arg("q"), py::arg("logits"), py::arg("threshold") = 0.3,
        R"doc(bcq_actions(q, logits, threshold=0.3) -> (N,) int32

BCQ's constrained greedy action per row by the engine's bcq_constrained_argmax: the argmax of
q (N, A) over the actions a with G(a|s) / max G(.|s) > threshold, G = softmax(logits) (N, A);
the lowest index on ties. threshold in [0, 0.99] (0 allows every action).)doc");

  m.def("bcq_q_loss", &bcq_q_loss_py, py::arg("params"), py::arg("bc_params"), py::arg("state"), py::arg("action"),
        py::arg("reward"), py::arg("next_state"), py::arg("done"), py::arg("discount"), py::kw_only(),
        py::arg("target_params") = py::none(), py::arg("threshold") = 0.3, py::arg("hidden") = 32, py::arg("bc_hidden") = 32,
        py::arg("actions") = 3,
        R"doc(bcq_q_loss(params, bc_params, state, action, reward, next_state, done, discount, *, target_params=None,
           threshold=0.3, hidden=32, bc_hidden=32, actions=3) -> (loss, targets, gradient)

The Q half of one BCQ step (bcq_train_step before its clip, Adam step and BC update): the targets
y_i = r_i + discount_i (1 - done_i) Q'(s'_i, a*_i), a*_i the constrained argmax of Q(s'_i, .) under
the BC network's logits at s'_i (engine's bcq_targets), the squared Bellman error mean_i (Q(s_i, a_i) - y_i)^2
and its gradient with respect to params. The batch arguments are dqn_targets'.)doc");
}

}  // namespace

// The compiled half of the package maorl (harness/python/maorl/__init__.py
// re-exports it; maorl.gym wraps GridWorld as a gymnasium.Env).
PYBIND11_MODULE(_core, m) {
  m.doc() = R"doc(MAORL engine from Python: GridWorld, the offline dataset, alignment, runs and snapshots.

The functions call the C++ engine (the same code as the `maorl` binary), so
results equal the command line's bit for bit. Engine errors are raised as
ValueError (bad arguments or data) or OSError (files), with the engine's
one-line message. See docs/python.md.)doc";

  const py::dict helpers = init_helpers();
  m.attr("Discrete") = helpers["Discrete"];
  m.attr("LayoutError") = helpers["LayoutError"];
  m.attr("Box") = helpers["Box"];
  m.attr("__version__") = "0.1.0";
  m.attr("isa") = build_isa_name();

  def_gridworld(m, helpers);
  def_dataset_and_align(m);
  def_runs(m);
  def_snapshots(m);
  def_baselines(m);

  m.attr("read_metrics") = helpers["read_metrics"];
  m.attr("transition_rows") = helpers["transition_rows"];
}
