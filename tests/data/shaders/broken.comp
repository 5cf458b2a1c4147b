#version 430
layout(local_size_x = 1) in;
#include "include/helper.glsl"
void main() {
    float x = helper();
    undeclared_in_main = x;
}
