"""GLSL 3.30 sources of the scene's programs.

- shapes: instanced capsules / ellipsoids / boxes / arrows with hemisphere + key + fill light;
- floor: a tessellated square that follows the camera (tiles, anti-aliased grid, axes, the
  soft shadows; fog per vertex) and a sky gradient drawn behind everything;
- shadow: one floor quad per shadow caster (a capsule segment), giving an analytic soft shadow
  of the key light plus contact occlusion; it redraws the floor darkened, MIN-blended over
  the floor, so overlapping shadows do not darken twice;
- hud: pixel-space textured quads for text and panels.
Colours are given in sRGB and shaded in linear light.
"""

COMMON = """
#version 330
const vec3 SKY_ZENITH = vec3(0.32, 0.45, 0.66);
const vec3 SKY_HORIZON = vec3(0.80, 0.84, 0.88);
// gamma 2 instead of 2.2: squares and square roots cost far less than pow() on llvmpipe
vec3 to_linear(vec3 c) { return c * c; }
vec3 to_srgb(vec3 c) { return sqrt(clamp(c, 0.0, 1.0)); }
vec3 sky(vec3 d) { return mix(SKY_HORIZON, SKY_ZENITH, sqrt(clamp(d.y, 0.0, 1.0))); }
"""

SHAPE_VS = COMMON + """
uniform mat4 u_viewproj;
uniform vec3 u_eye;
uniform float u_fog;
in vec3 in_pos;
in vec3 in_normal;
in float in_side;
in vec3 i_r0;
in vec3 i_r1;
in vec3 i_r2;
in vec3 i_pos;
in vec3 i_scale;
in vec2 i_params;
in vec4 i_color;
out vec3 v_world;
out vec3 v_normal;
out vec4 v_color;
out vec4 v_fog;
void main() {
    mat3 R = mat3(i_r0, i_r1, i_r2);
    vec3 local = (in_pos * i_params.x + vec3(0.0, in_side * i_params.y, 0.0)) * i_scale;
    v_world = R * local + i_pos;
    v_normal = R * (in_normal / i_scale);
    v_color = vec4(to_linear(i_color.rgb), i_color.a);
    vec3 to_v = v_world - u_eye;
    float dist = length(to_v);
    v_fog = vec4(to_linear(sky(to_v / dist)), exp(-u_fog * max(dist - 25.0, 0.0)));
    gl_Position = u_viewproj * vec4(v_world, 1.0);
}
"""

SHAPE_FS = COMMON + """
uniform vec3 u_eye;
uniform vec3 u_light;
in vec3 v_world;
in vec3 v_normal;
in vec4 v_color;
in vec4 v_fog;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 v = normalize(u_eye - v_world);
    float key = max(dot(n, u_light), 0.0);
    float fill = max(dot(n, normalize(vec3(-u_light.x, 0.25, -u_light.z))), 0.0);
    vec3 hemi = mix(vec3(0.28, 0.25, 0.22), vec3(0.50, 0.58, 0.72), n.y * 0.5 + 0.5);
    float ao = mix(0.45, 1.0, smoothstep(0.0, 0.30, v_world.y));
    float sh = max(dot(n, normalize(u_light + v)), 0.0);
    sh *= sh; sh *= sh; sh *= sh; sh *= sh; sh *= sh;  // ^32
    float rim = 1.0 - max(dot(n, v), 0.0);
    rim = rim * rim * rim * 0.22;
    vec3 c = v_color.rgb * (hemi * 0.75 * ao + key * vec3(1.0, 0.94, 0.86) * 1.05 + fill * 0.22)
           + vec3(sh * 0.18 * key) + rim * vec3(0.55, 0.65, 0.85) * ao;
    f_color = vec4(to_srgb(mix(v_fog.rgb, c, v_fog.a)), v_color.a);
}
"""

FLOOR_VS = COMMON + """
uniform mat4 u_viewproj;
uniform vec3 u_eye;
uniform vec2 u_origin;
uniform float u_fog;
in vec2 in_xz;
out vec2 v_xz;
out vec4 v_fog;
void main() {
    vec3 p = vec3(in_xz.x + u_origin.x, 0.0, in_xz.y + u_origin.y);
    v_xz = p.xz;
    vec3 to_v = p - u_eye;
    float dist = length(to_v);
    v_fog = vec4(sky(to_v / dist), exp(-u_fog * max(dist - 25.0, 0.0)));
    gl_Position = u_viewproj * vec4(p, 1.0);
}
"""

FLOOR_COMMON = """
float grid(vec2 p, vec2 w, float width_px) {
    vec2 q = abs(fract(p - 0.5) - 0.5) / w;
    float line = clamp(width_px * 0.5 + 0.5 - min(q.x, q.y), 0.0, 1.0);
    return line * (1.0 - smoothstep(0.08, 0.35, max(w.x, w.y)));
}
// the floor at xz, darkened by shade (1 = unshadowed), faded into the fog colour
// The 1 m checker box-filtered over the pixel's footprint ``w`` (analytic antialiasing, after
// Inigo Quilez's "filterable procedurals"): the integral of the square wave over the footprint,
// so far cells fade to their mean instead of aliasing into moire near the horizon.
float checker_filtered(vec2 p, vec2 w) {
    w = max(w, vec2(1e-4));
    vec2 i = 2.0 * (abs(fract((p - 0.5 * w) * 0.5) - 0.5)
                    - abs(fract((p + 0.5 * w) * 0.5) - 0.5)) / w;
    return 0.5 - 0.5 * i.x * i.y;
}

vec4 floor_color(vec2 xz, float shade, vec4 fog) {
    if (fog.a < 0.01) return vec4(fog.rgb, 1.0);  // lost in the haze: skip the pattern
    vec2 w1 = fwidth(xz);
    float checker = checker_filtered(xz, w1 * 1.5);
    vec3 albedo = mix(vec3(0.72, 0.71, 0.68), vec3(0.67, 0.66, 0.63), checker);
    float wmax = max(w1.x, w1.y);
    if (wmax < 0.35) albedo = mix(albedo, vec3(0.45, 0.45, 0.45), grid(xz, w1, 1.4) * 0.75);
    if (wmax < 0.09) {
        albedo = mix(albedo, vec3(0.58, 0.58, 0.57), grid(xz * 4.0, w1 * 4.0, 1.0) * 0.3);
    }
    vec2 ax = abs(xz) / max(w1, vec2(1e-6));
    albedo = mix(albedo, vec3(0.78, 0.25, 0.22), clamp(1.5 - ax.y, 0.0, 1.0) * 0.85);
    albedo = mix(albedo, vec3(0.22, 0.38, 0.82), clamp(1.5 - ax.x, 0.0, 1.0) * 0.85);
    vec3 c = albedo * (0.58 + 0.42 * shade) * mix(0.5, 1.0, shade);
    return vec4(mix(fog.rgb, c, fog.a), 1.0);
}
"""

FLOOR_FS = "#version 330\n" + FLOOR_COMMON + """
in vec2 v_xz;
in vec4 v_fog;
out vec4 f_color;
void main() {
    f_color = floor_color(v_xz, 1.0, v_fog);
}
"""

SKY_VS = """
#version 330
uniform mat4 u_inv_viewproj;
noperspective out vec4 v_far;
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2) * 2.0 - 1.0;
    v_far = u_inv_viewproj * vec4(p, 1.0, 1.0);
    gl_Position = vec4(p, 1.0, 1.0);
}
"""

SKY_FS = COMMON + """
uniform vec3 u_eye;
noperspective in vec4 v_far;
out vec4 f_color;
void main() {
    f_color = vec4(sky(normalize(v_far.xyz / v_far.w - u_eye)), 1.0);
}
"""

SHADOW_VS = COMMON + """
uniform mat4 u_viewproj;
uniform vec3 u_light;
uniform vec3 u_eye;
uniform float u_fog;
in vec2 in_corner;
in vec3 i_a;
in vec3 i_b;
in float i_radius;
out vec3 v_floor;
out vec4 v_fog;
flat out vec3 v_a;
flat out vec3 v_b;
flat out float v_r;
void main() {
    vec3 a = i_a;
    vec3 b = i_b;
    // the key light's shadow: the segment projected along the light, widened by the radius
    // and the penumbra (as wide as the fragment shader's, at the highest end)
    vec2 pa = a.xz - u_light.xz * (max(a.y, 0.0) / u_light.y);
    vec2 pb = b.xz - u_light.xz * (max(b.y, 0.0) / u_light.y);
    float h = max(max(a.y, b.y), 0.0);
    float reach = i_radius + 0.02 + 0.10 * h / u_light.y + 0.15 * i_radius + 0.01;
    vec2 lo = min(pa, pb) - reach;
    vec2 hi = max(pa, pb) + reach;
    // contact occlusion reaches 4 radii, and only from a part that low
    if (min(a.y, b.y) < 4.0 * i_radius) {
        lo = min(lo, min(a.xz, b.xz) - 4.0 * i_radius);
        hi = max(hi, max(a.xz, b.xz) + 4.0 * i_radius);
    }
    vec2 xz = mix(lo, hi, in_corner);
    v_floor = vec3(xz.x, 0.0, xz.y);
    vec3 to_v = v_floor - u_eye;
    float dist = length(to_v);
    v_fog = vec4(sky(to_v / dist), exp(-u_fog * max(dist - 25.0, 0.0)));
    v_a = a;
    v_b = b;
    v_r = i_radius;
    gl_Position = u_viewproj * vec4(v_floor, 1.0);
}
"""

SHADOW_FS = "#version 330\n" + FLOOR_COMMON + """
uniform vec3 u_light;
in vec3 v_floor;
in vec4 v_fog;
flat in vec3 v_a;
flat in vec3 v_b;
flat in float v_r;
out vec4 f_color;
// closest points of segments p1q1 and p2q2 (Ericson, Real-Time Collision Detection 5.1.9)
float seg_dist(vec3 p1, vec3 q1, vec3 p2, vec3 q2, out float t_out) {
    vec3 d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
    float a = dot(d1, d1), e = dot(d2, d2), f = dot(d2, r);
    float s, t;
    float c = dot(d1, r);
    if (a < 1e-10) {
        s = 0.0;
        t = clamp(f / e, 0.0, 1.0);
    } else {
        float b = dot(d1, d2);
        float den = a * e - b * b;
        s = den > 1e-10 ? clamp((b * f - c * e) / den, 0.0, 1.0) : 0.0;
        t = (b * s + f) / e;
        if (t < 0.0) { t = 0.0; s = clamp(-c / a, 0.0, 1.0); }
        else if (t > 1.0) { t = 1.0; s = clamp((b - c) / a, 0.0, 1.0); }
    }
    t_out = t;
    return length((p1 + d1 * s) - (p2 + d2 * t));
}
// distance from point p to segment ab
float point_seg(vec3 p, vec3 a, vec3 b) {
    vec3 ab = b - a;
    float s = clamp(dot(p - a, ab) / max(dot(ab, ab), 1e-10), 0.0, 1.0);
    return length(p - (a + ab * s));
}
void main() {
    const float REACH = 20.0;
    float t;
    // key-light shadow: how close the ray from this floor point toward the light passes
    float d = seg_dist(v_a, v_b, v_floor, v_floor + u_light * REACH, t);
    float w = 0.02 + 0.10 * t * REACH + 0.15 * v_r;
    float shadow = 1.0 - smoothstep(-w, w, d - v_r);
    // contact occlusion: 1/d^2 falloff of a sphere's occlusion, cut to zero at 4 radii
    float d0 = point_seg(v_floor, v_a, v_b);
    float rr = v_r * v_r;
    float ao = clamp(rr / max(d0 * d0, 1e-6) - 0.0625, 0.0, 1.0);
    float shade = 1.0 - max(0.62 * shadow, 0.75 * ao);
    if (shade > 0.995) discard;
    f_color = floor_color(v_floor.xz, shade, v_fog);
}
"""

HUD_VS = """
#version 330
uniform vec2 u_viewport;
in vec2 in_corner;
in vec4 i_rect;
in vec4 i_uv;
in vec4 i_color;
out vec2 v_uv;
out vec4 v_color;
void main() {
    vec2 p = mix(i_rect.xy, i_rect.zw, in_corner);
    v_uv = mix(i_uv.xy, i_uv.zw, in_corner);
    v_color = i_color;
    gl_Position = vec4(p.x / u_viewport.x * 2.0 - 1.0, 1.0 - p.y / u_viewport.y * 2.0, 0.0, 1.0);
}
"""

HUD_FS = """
#version 330
uniform sampler2D u_atlas;
in vec2 v_uv;
in vec4 v_color;
out vec4 f_color;
void main() {
    float cover = texture(u_atlas, v_uv / vec2(textureSize(u_atlas, 0))).r;
    f_color = vec4(v_color.rgb, v_color.a * cover);
}
"""
