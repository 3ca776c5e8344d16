// sky.glsl — the analytic sky, shared by the sky, terrain (ambient, aerial perspective) passes.
// Mirrors cu_sky_radiance / cu_sky_ambient of systems/terrain/sky.h (Preetham, Shirley & Smits
// 1999 with the below-horizon and after-sunset extensions documented there): everything that
// does not depend on the view direction (Perez coefficients, zenith values, normalisation, the
// evaluation sun, exposure × night, the 9 irradiance SH coefficients) is computed once on the CPU
// by cu_sky_setup and passed in as uniforms; only the per-direction part runs here.
// Without those uniforms (u_sky_valid = 0) a zenith-to-horizon gradient that follows the sun is used.
uniform int u_sky_valid;
uniform float u_sky_perez[15]; // [channel Y,x,y][A..E]
uniform vec3 u_sky_zenith;     // Yz, xz, yz
uniform vec3 u_sky_norm;       // 1 / F(0, θs) per channel
uniform vec3 u_sky_sun_eval;
uniform float u_sky_scale;     // exposure × night
uniform vec3 u_sky_sh[9];      // irradiance SH (cosine-convolved)
uniform float u_sky_ambient_scale; // CU_SKY_PHYSICAL_SCALE / exposure

float cu_perez(int c, float cos_theta, float gamma, float cos_gamma) {
    float ct = max(cos_theta, 0.001);
    float A = u_sky_perez[c * 5 + 0], B = u_sky_perez[c * 5 + 1], C = u_sky_perez[c * 5 + 2];
    float D = u_sky_perez[c * 5 + 3], E = u_sky_perez[c * 5 + 4];
    return (1.0 + A * exp(B / ct)) * (1.0 + C * exp(D * gamma) + E * cos_gamma * cos_gamma);
}

vec3 cu_sky_above(vec3 d) {
    float cg = clamp(dot(d, u_sky_sun_eval), -1.0, 1.0);
    float g = acos(cg);
    float Y = max(u_sky_zenith.x * cu_perez(0, d.y, g, cg) * u_sky_norm.x, 0.0);
    float x = u_sky_zenith.y * cu_perez(1, d.y, g, cg) * u_sky_norm.y;
    float y = max(u_sky_zenith.z * cu_perez(2, d.y, g, cg) * u_sky_norm.z, 1e-6);
    float X = x / y * Y, Z = (1.0 - x - y) / y * Y;
    vec3 rgb = vec3(3.2404542 * X - 1.5371385 * Y - 0.4985314 * Z,
                    -0.9692660 * X + 1.8760108 * Y + 0.0415560 * Z,
                    0.0556434 * X - 0.2040259 * Y + 1.0572252 * Z);
    return max(rgb, vec3(0.0)) * u_sky_scale;
}

vec3 cu_sky_gradient(vec3 dir, vec3 sun) {
    float day = smoothstep(-0.08, 0.35, sun.y);
    vec3 zenith = mix(vec3(0.012, 0.018, 0.045), vec3(0.10, 0.24, 0.62), day);
    vec3 horizon = mix(vec3(0.30, 0.14, 0.08), vec3(0.55, 0.66, 0.82), day);
    vec3 col = mix(horizon, zenith, pow(max(dir.y, 0.0), 0.45));
    if (dir.y < 0.0) col = horizon * mix(1.0, 0.75, min(-dir.y * 4.0, 1.0));
    float mu = max(dot(dir, sun), 0.0);
    col += vec3(1.0, 0.8, 0.6) * 0.35 * pow(mu, 12.0) * smoothstep(-0.1, 0.05, sun.y);
    return col;
}

// Radiance along unit `dir` (linear RGB, sun irradiance 1); `sun` is the unit vector to the sun.
vec3 cu_sky(vec3 dir, vec3 sun) {
    if (u_sky_valid == 0) return cu_sky_gradient(dir, sun);
    if (dir.y >= 0.0) return cu_sky_above(dir);
    float hl = length(dir.xz);
    vec3 h = hl > 1e-12 ? vec3(dir.x / hl, 0.0, dir.z / hl) : vec3(1.0, 0.0, 0.0);
    return cu_sky_above(h) * (0.1 + 0.9 * exp(dir.y / 0.05));
}

// Ambient sky irradiance on a surface of unit normal n beside a sun of irradiance 1 (sky.h's
// cu_sky_ambient); a Lambert surface of albedo ρ reflects ρ/π·(sun term + this).
vec3 cu_sky_ambient(vec3 n, vec3 sun) {
    if (u_sky_valid == 0) return 3.0 * cu_sky_gradient(vec3(0.0, 1.0, 0.0), sun) * (0.5 + 0.5 * n.y);
    float y[9];
    y[0] = 0.282094791773878;
    y[1] = 0.488602511902920 * n.y;
    y[2] = 0.488602511902920 * n.z;
    y[3] = 0.488602511902920 * n.x;
    y[4] = 1.092548430592079 * n.x * n.y;
    y[5] = 1.092548430592079 * n.y * n.z;
    y[6] = 0.315391565252520 * (3.0 * n.z * n.z - 1.0);
    y[7] = 1.092548430592079 * n.x * n.z;
    y[8] = 0.546274215296040 * (n.x * n.x - n.y * n.y);
    vec3 e = vec3(0.0);
    for (int k = 0; k < 9; k++) e += u_sky_sh[k] * y[k];
    return max(e, vec3(0.0)) * u_sky_ambient_scale;
}

// ---- the sky LUT: cu_sky over all directions in a small lat-long texture, rendered once per
// sky change (sky_lut.frag), so the full-screen sky and the per-vertex haze cost one lookup.
// u = φ/2π with φ = atan2(z, x); v = 0.5 + 0.5·sign(e)·sqrt(|e|/(π/2)), e = elevation: the square
// root puts more rows near the horizon, where the below-horizon falloff is steep.
uniform sampler2D u_sky_lut;

vec2 cu_sky_lut_uv(vec3 d) {
    float phi = atan(d.z, d.x);
    float e = asin(clamp(d.y, -1.0, 1.0));
    return vec2(phi / 6.28318531 + 0.5, 0.5 + 0.5 * sign(e) * sqrt(abs(e) / 1.57079633));
}

vec3 cu_sky_lut_dir(vec2 uv) {
    float phi = (uv.x - 0.5) * 6.28318531;
    float s = uv.y * 2.0 - 1.0;
    float e = sign(s) * s * s * 1.57079633;
    return vec3(cos(e) * cos(phi), sin(e), cos(e) * sin(phi));
}

vec3 cu_sky_fast(vec3 d) { return textureLod(u_sky_lut, cu_sky_lut_uv(d), 0.0).rgb; }
