#version 430
// G-buffer raster pass: world-space attributes for the fragment stage.
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;

uniform mat4 u_model;
uniform mat3 u_normal_matrix;   // inverse transpose of u_model's 3x3
uniform mat4 u_view;
uniform mat4 u_view_projection;
#if MOTION_VECTORS
uniform mat4 u_previous_model;
uniform mat4 u_previous_view_projection;
out vec4 v_previous_clip;
out vec4 v_clip;
#endif

out vec3 v_world;
out vec3 v_object;
out vec3 v_normal;
out vec2 v_uv;
out float v_view_depth;

void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    v_world = world.xyz;
    v_object = in_position;
    v_normal = u_normal_matrix * in_normal;
    v_uv = in_uv;
    v_view_depth = -(u_view * world).z;
    gl_Position = u_view_projection * world;
#if MOTION_VECTORS
    v_clip = gl_Position;
    v_previous_clip = u_previous_view_projection * (u_previous_model * vec4(in_position, 1.0));
#endif
}
