anymorph_add_suite(test_experiments SOURCES test_robustness.cpp test_draw.cpp test_commands.cpp test_results_page.cpp
                   LIBS anymorph_figures anymorph_draw anymorph_rl)
