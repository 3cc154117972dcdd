maorl_component(maorl_env maorl_core)
