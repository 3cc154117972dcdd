#include <cstdio>
int main() { std::puts("maorl: not yet built"); return 1; }
