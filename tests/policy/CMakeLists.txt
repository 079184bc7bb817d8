anymorph_add_suite(test_policy
  SOURCES test_layers.cpp test_parity.cpp test_optim.cpp test_safetensors.cpp test_cli.cpp test_gemm.cpp test_softmax.cpp test_pointwise.cpp
  LIBS anymorph_policy_tools)
