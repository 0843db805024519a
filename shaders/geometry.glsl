// Twin of src/geometry/intersect.rs: the watertight ray/triangle test (Woop,
// Benthin and Wald, JCGT 2013), the conservative slab test (Ize 2013), and the
// integer-ULP ray-origin offset (Wächter and Binder, Ray Tracing Gems ch. 6).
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

// Moves p off its surface along n by a few ulps of p (an absolute amount near 0).
vec3 offset_ray_origin(vec3 p, vec3 n) {
    const float ORIGIN = 1.0 / 32.0;
    const float FLOAT_SCALE = 1.0 / 65536.0;
    const float INT_SCALE = 256.0;
    vec3 o;
    for (int k = 0; k < 3; k++) {
        int of_i = int(INT_SCALE * n[k]);
        int bits = floatBitsToInt(p[k]);
        float moved = intBitsToFloat(p[k] < 0.0 ? bits - of_i : bits + of_i);
        o[k] = abs(p[k]) < ORIGIN ? p[k] + FLOAT_SCALE * n[k] : moved;
    }
    return o;
}

#endif
