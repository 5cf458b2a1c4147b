#version 430
// The viewer's text overlay: a texture of text drawn over the top-left of the window.
in vec2 v_uv;
out vec4 out_color;
uniform sampler2D u_text;
void main() {
    out_color = texture(u_text, vec2(v_uv.x, 1.0 - v_uv.y));
}
