#include <catch2/catch.hpp>
int dummy_st;
