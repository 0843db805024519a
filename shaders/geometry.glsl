// Twin of src/geometry/intersect.rs: the watertight ray/triangle test (Woop,
// Benthin and Wald, JCGT 2013), the conservative slab test (Ize 2013), and the
// error-bound ray offsets and spawn points (pbrt-v4's OffsetRayOrigin).
#ifndef HEMI_GEOMETRY_GLSL
#define HEMI_GEOMETRY_GLSL

// γ_n = n·u/(1 − n·u) with u = 2⁻²⁴. The CPU scales far distances by 1 + 2γ₃;
// here 1/d may be off by 2.5 ulp (Vulkan's OpFDiv precision), not 0.5, so the
// bound grows to γ₅. Only which boxes are visited can differ, never a hit.
const float GAMMA5 = 5.0 * 5.9604645e-8 / (1.0 - 5.0 * 5.9604645e-8);

struct Ray {
    vec3 origin;
    vec3 dir;
    float t_max;
};

struct RayPrecomp {
    vec3 origin;
    vec3 inv_dir;
    bool zero_dir;
    uint kx;
    uint ky;
    uint kz;
    float sx;
    float sy;
    float sz;
};

uint max_dim(vec3 v) {
    vec3 a = abs(v);
    if (a.x > a.y) {
        return a.x > a.z ? 0u : 2u;
    }
    return a.y > a.z ? 1u : 2u;
}

RayPrecomp ray_precomp(Ray ray) {
    RayPrecomp r;
    vec3 d = ray.dir;
    r.kz = max_dim(d);
    r.kx = (r.kz + 1u) % 3u;
    r.ky = (r.kx + 1u) % 3u;
    if (d[r.kz] < 0.0) {
        uint t = r.kx;
        r.kx = r.ky;
        r.ky = t;
    }
    r.sz = 1.0 / d[r.kz];
    r.sx = d[r.kx] * r.sz;
    r.sy = d[r.ky] * r.sz;
    r.origin = ray.origin;
    r.inv_dir = 1.0 / d;
    r.zero_dir = any(isinf(r.inv_dir)) || any(isnan(r.inv_dir));
    return r;
}

// Entry distance into the box, or +∞ on a miss. GLSL's min/max are undefined
// for NaN, so an axis with a zero direction component is decided explicitly:
// unconstrained when the origin lies in the closed slab, a miss otherwise
// (the CPU reaches the same answer through its NaN mask).
float slab(RayPrecomp r, vec3 bmin, vec3 bmax, float t_max) {
    const float INF = uintBitsToFloat(0x7f800000u);
    vec3 t0 = (bmin - r.origin) * r.inv_dir;
    vec3 t1 = (bmax - r.origin) * r.inv_dir;
    vec3 tnear = min(t0, t1);
    vec3 tfar = max(t0, t1) * (1.0 + 2.0 * GAMMA5);
    if (r.zero_dir) {
        for (int k = 0; k < 3; k++) {
            if (isinf(r.inv_dir[k]) || isnan(r.inv_dir[k])) {
                if (r.origin[k] >= bmin[k] && r.origin[k] <= bmax[k]) {
                    tnear[k] = -INF;
                    tfar[k] = INF;
                } else {
                    return INF;
                }
            }
        }
    }
    float enter = max(max(max(tnear.x, tnear.y), tnear.z), 0.0);
    float exit_t = min(min(min(tfar.x, tfar.y), tfar.z), t_max);
    return enter <= exit_t ? enter : INF;
}

// Watertight ray/triangle test; returns false on a miss, else t and (b1, b2).
bool intersect_triangle(RayPrecomp r, vec3 p0, vec3 p1, vec3 p2, float t_max,
                        out float t, out float b1, out float b2) {
    vec3 a = p0 - r.origin;
    vec3 b = p1 - r.origin;
    vec3 c = p2 - r.origin;
    float ax = a[r.kx] - r.sx * a[r.kz];
    float ay = a[r.ky] - r.sy * a[r.kz];
    float bx = b[r.kx] - r.sx * b[r.kz];
    float by = b[r.ky] - r.sy * b[r.kz];
    float cx = c[r.kx] - r.sx * c[r.kz];
    float cy = c[r.ky] - r.sy * c[r.kz];
    precise float u = cx * by - cy * bx;
    precise float v = ax * cy - ay * cx;
    precise float w = bx * ay - by * ax;
#ifdef HEMI_FLOAT64
    if (u == 0.0 || v == 0.0 || w == 0.0) {
        u = float(double(cx) * double(by) - double(cy) * double(bx));
        v = float(double(ax) * double(cy) - double(ay) * double(cx));
        w = float(double(bx) * double(ay) - double(by) * double(ax));
    }
#endif
    if ((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) {
        return false;
    }
    float det = u + v + w;
    if (det == 0.0) {
        return false;
    }
    float az = r.sz * a[r.kz];
    float bz = r.sz * b[r.kz];
    float cz = r.sz * c[r.kz];
    float t_scaled = u * az + v * bz + w * cz;
    if (det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det)) {
        return false;
    }
    if (det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det)) {
        return false;
    }
    float inv_det = 1.0 / det;
    t = t_scaled * inv_det;
    if (!(t > 0.0 && t < t_max)) {
        return false;
    }
    b1 = v * inv_det;
    b2 = w * inv_det;
    return true;
}

// gamma(OFFSET_GAMMA_N) of src/geometry/intersect.rs, u = 2⁻²⁴.
const float OFFSET_U = float(OFFSET_GAMMA_N) * 5.9604645e-8;
const float OFFSET_GAMMA = OFFSET_U / (1.0 - OFFSET_U);
const float SHADOW_END_SCALE = 8.0;

vec3 surface_point(vec3 p0, vec3 p1, vec3 p2, float b1, float b2) {
    return p0 * (1.0 - b1 - b2) + p1 * b1 + p2 * b2;
}

// Lifts p off its surface along n by the triangle's error bound: γ·scale·|n|₁
// (pbrt-v4's OffsetRayOrigin with the bound precomputed per triangle).
vec3 offset_ray_origin(vec3 p, float scale, vec3 n) {
    return p + n * (OFFSET_GAMMA * scale * (abs(n.x) + abs(n.y) + abs(n.z)));
}

// inset_barycentrics: moves (b0, b1, b2) to at least `floor` from each edge,
// keeping its proportions; the centroid when the triangle has no room.
vec2 inset_barycentrics(vec3 b, vec3 floor_b) {
    float room = 1.0 - (floor_b.x + floor_b.y + floor_b.z);
    if (!(room > 0.25)) {
        return vec2(1.0 / 3.0);
    }
    vec3 excess = max(b - floor_b, vec3(0.0));
    float total = excess.x + excess.y + excess.z;
    if (!(total > 0.0)) {
        return vec2(1.0 / 3.0);
    }
    float w = room / total;
    return vec2(floor_b.y + w * excess.y, floor_b.z + w * excess.z);
}

// The hit point kept the offset distance inside the triangle's edges, so a
// spawned ray cannot start past a neighbouring wall at a concave corner.
vec3 spawn_point(vec3 p0, vec3 p1, vec3 p2, float b1, float b2, vec4 errors) {
    float d = OFFSET_GAMMA * errors.x;
    vec3 floor_b = d * errors.yzw;
    float b0 = 1.0 - b1 - b2;
    if (b0 >= floor_b.x && b1 >= floor_b.y && b2 >= floor_b.z && floor_b.x + floor_b.y + floor_b.z < 0.75) {
        return surface_point(p0, p1, p2, b1, b2);
    }
    vec2 b = inset_barycentrics(vec3(b0, b1, b2), floor_b);
    return surface_point(p0, p1, p2, b.x, b.y);
}

// A shadow ray from `origin` to q lifted off its surface towards the shading
// side, by an error bound at least SHADOW_END_SCALE × the ray's extent, so it
// ends clear of the traversal's cull margin; t_max = 1.
Ray shadow_ray_to(vec3 origin, vec3 q, float q_scale, vec3 q_normal) {
    vec3 e = abs(q - origin);
    float length_max = max(max(e.x, e.y), e.z);
    vec3 end_p = offset_ray_origin(q, max(q_scale, SHADOW_END_SCALE * length_max), q_normal);
    Ray r;
    r.origin = origin;
    r.dir = end_p - origin;
    r.t_max = 1.0;
    return r;
}

#endif
