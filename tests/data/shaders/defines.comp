#version 430
layout(local_size_x = 1) in;
#include "include/helper_ok.glsl"
#include "include/helper_ok.glsl"
layout(std430, binding = 0) buffer Out { float values[]; };
void main() {
    values[0] = float(ANSWER);
    values[1] = SCALE * helper_ok();
#if FLAG
    values[2] = 1.0;
#else
    values[2] = -1.0;
#endif
}
