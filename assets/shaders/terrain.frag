#version 330 core
// Terrain shading (docs/contract.md §5.7), sky.h's convention: ρ/π · (I0·max(0, n·L)·shadow + ambient), then
// aerial perspective toward the horizon sky; everything but the shadow comes per vertex
// (terrain.vert), already weighted by the haze and the exposure. u_shadow is the cloud-shadow
// hook: the fraction of sunlight reaching the ground over [origin, origin+extent] in (x, z) (a
// 1×1 white texture when there are no shadows: all lit).
in vec2 v_shadow_uv;
in vec3 v_shadowed;
in vec3 v_rest;
uniform sampler2D u_shadow;
out vec4 o_color;
void main() {
#ifdef CU_NO_SHADOW // the renderer's variant when nothing is shadowed (the same colour: × 1.0)
    o_color = vec4(v_shadowed + v_rest, 1.0);
#else
    o_color = vec4(v_shadowed * texture(u_shadow, v_shadow_uv).r + v_rest, 1.0);
#endif
}
