// Twin of src/cpu/kernel.rs: one path sample (the seed's NEE + cosine-bounce
// estimator, or both combined by MIS), same function names, same random
// dimensions, same roulette.
#ifndef HEMI_KERNEL_GLSL
#define HEMI_KERNEL_GLSL

#include "common.glsl"
#include "rng.glsl"
#include "sampling.glsl"
#include "geometry.glsl"
#include "texture.glsl"
#include "lights.glsl"
#ifdef HEMI_RAY_QUERY
#include "trace_rq.glsl"
#else
#include "trace_bvh.glsl"
#endif

// The skips of src/specialize.rs, one specialisation constant each (false: the
// general kernel). The host fixes them when it creates the pipeline, so the
// driver compiles skipped code out.
layout(constant_id = SPEC_ID_SKIP_NEE) const bool SKIP_NEE = false;
layout(constant_id = SPEC_ID_SKIP_LIGHT_CDF) const bool SKIP_LIGHT_CDF = false;
layout(constant_id = SPEC_ID_SKIP_TEXTURES) const bool SKIP_TEXTURES = false;
layout(constant_id = SPEC_ID_SKIP_VERTEX_COLORS) const bool SKIP_VERTEX_COLORS = false;
layout(constant_id = SPEC_ID_SKIP_SKY) const bool SKIP_SKY = false;
layout(constant_id = SPEC_ID_SKIP_HIT_EMISSION) const bool SKIP_HIT_EMISSION = false;
layout(constant_id = SPEC_ID_SKIP_SHADOW_CULL) const bool SKIP_SHADOW_CULL = false;
layout(constant_id = SPEC_ID_SKIP_ZERO_THROUGHPUT) const bool SKIP_ZERO_THROUGHPUT = false;
layout(constant_id = SPEC_ID_SKIP_LAST_BOUNCE) const bool SKIP_LAST_BOUNCE = false;

struct RayCounts {
    uint camera;
    uint bounce;
    uint shadow;
    // A spawned ray that hit the triangle it left from, or a shadow ray
    // blocked by either of its ends (RayCounts::self_hits). Light leaks need
    // the scene's enclosure and are counted on the CPU only.
    uint self_hits;
};

struct Shading {
    vec3 albedo;
    vec3 emission;
};

vec2 interpolate2(vec2 a, vec2 b, vec2 c, float b1, float b2) {
    return a * (1.0 - b1 - b2) + b * b1 + c * b2;
}

vec2 tri_uv(uint set, uvec3 i, float b1, float b2) {
    if (set == 1u) {
        return interpolate2(vec2(uv1[2u * i.x], uv1[2u * i.x + 1u]), vec2(uv1[2u * i.y], uv1[2u * i.y + 1u]),
                            vec2(uv1[2u * i.z], uv1[2u * i.z + 1u]), b1, b2);
    }
    return interpolate2(vec2(uv0[2u * i.x], uv0[2u * i.x + 1u]), vec2(uv0[2u * i.y], uv0[2u * i.y + 1u]),
                        vec2(uv0[2u * i.z], uv0[2u * i.z + 1u]), b1, b2);
}

Shading shade(uint tri, float b1, float b2, bool need_albedo, bool need_emission) {
    Material mat = materials[tri_material[tri]];
    uvec3 i = uvec3(indices[3u * tri], indices[3u * tri + 1u], indices[3u * tri + 2u]);
    Shading s;
    s.albedo = vec3(0.0);
    if (need_albedo) {
        s.albedo = mat.base_color.xyz;
        if (!SKIP_TEXTURES && mat.base_tex.texture != NO_TEXTURE) {
            vec2 uv = texref_transform(mat.base_tex, tri_uv(mat.base_tex.texcoord, i, b1, b2));
            s.albedo *= texture_sample(mat.base_tex.texture, uv).xyz;
        }
        if (!SKIP_VERTEX_COLORS && params.vertex_colors != 0u) {
            s.albedo *= colors[i.x].xyz * (1.0 - b1 - b2) + colors[i.y].xyz * b1 + colors[i.z].xyz * b2;
        }
        s.albedo = clamp(s.albedo, vec3(0.0), vec3(1.0));
    }
    s.emission = need_emission ? mat.emission : vec3(0.0);
    if (!SKIP_TEXTURES && s.emission != vec3(0.0) && mat.emissive_tex.texture != NO_TEXTURE) {
        vec2 uv = texref_transform(mat.emissive_tex, tri_uv(mat.emissive_tex.texcoord, i, b1, b2));
        s.emission *= texture_sample(mat.emissive_tex.texture, uv).xyz;
    }
    return s;
}

// Camera::direction, with tan(yfov/2) and the aspect ratio computed on the host.
vec3 camera_direction(float px, float py) {
    float sx = (2.0 * px / float(params.width) - 1.0) * params.tan_half * params.aspect;
    float sy = (1.0 - 2.0 * py / float(params.height)) * params.tan_half;
    vec3 d = params.cam_right * sx;
    d = d + params.cam_up * sy;
    d = d + params.cam_back * -1.0;
    return d;
}

Ray camera_ray(uint x, uint y, Rng rng) {
    vec2 jitter = rng_get2(rng, DIM_PIXEL_X);
    float px = float(x) + jitter.x;
    float py = float(y) + jitter.y;
    Ray r;
    r.origin = params.cam_origin;
    r.dir = normalize(camera_direction(px, py));
    r.t_max = uintBitsToFloat(0x7f800000u);
    return r;
}

// light_pdf_solid_angle: pick pmf · d²/(A·cosθ_light), for both sides of an MIS weight.
float light_pdf_solid_angle(float pick_pmf, float d2, Light light, float cos_l) {
    return pick_pmf * d2 / (light.area * cos_l);
}

vec3 sample_direct(float u[DIM_PER_BOUNCE], uint tri, vec3 hit_p, vec3 origin, vec3 n, vec3 albedo,
                   inout RayCounts counts) {
    uint li = 0u;
    float pick_pmf = 1.0;
    if (!SKIP_LIGHT_CDF &&
        !lights_pick(params.light_pick, hit_p, u[DIM_LIGHT_PICK], li, pick_pmf)) {
        return vec3(0.0);
    }
    Light light = lights[li];
    vec2 b;
    vec3 q = lights_sample_point(li, u[DIM_LIGHT_U], u[DIM_LIGHT_V], b);
    vec3 to_light = q - hit_p;
    float d2 = dot(to_light, to_light);
    if (!(d2 > 0.0)) {
        return vec3(0.0);
    }
    vec3 wi = to_light / sqrt(d2);
    float cos_s = dot(n, wi);
    float cos_l = -dot(light.normal, wi);
    if (light.double_sided != 0u) {
        cos_l = abs(cos_l);
    }
    bool facing = cos_s > 0.0 && cos_l > 0.0;
    if (SKIP_SHADOW_CULL && !(facing && albedo != vec3(0.0))) {
        return vec3(0.0);
    }
    vec3 le = shade(light.tri, b.x, b.y, false, true).emission;
    if (SKIP_SHADOW_CULL && le == vec3(0.0)) {
        return vec3(0.0);
    }
    // The shadow ray ends at the light point kept off the light's edges and
    // lifted towards the shading point: it stops short of the light, no epsilon.
    vec3 ln = dot(light.normal, wi) < 0.0 ? light.normal : -light.normal;
    vec4 errors = tri_errors[light.tri];
    vec3 end_p = spawn_point(light.p0, light.p0 + light.e1, light.p0 + light.e2, b.x, b.y, errors);
    Ray shadow_ray = shadow_ray_to(origin, end_p, errors.x, ln);
    // It must leave the shading surface and reach the light's emitting side
    // (a coplanar light point passes the cosine tests by rounding alone).
    bool leaves = dot(n, shadow_ray.dir) > 0.0 && dot(ln, shadow_ray.dir) < 0.0;
    if (SKIP_SHADOW_CULL && !leaves) {
        return vec3(0.0);
    }
    // The general kernel traces every sampled light point's shadow ray and
    // zeroes what cannot carry light after it.
    counts.shadow++;
    uint blocker;
    if (trace_occluder(shadow_ray, blocker)) {
        if (leaves && (blocker == tri || blocker == light.tri)) {
            counts.self_hits++;
        }
        return vec3(0.0);
    }
    if (!(facing && leaves)) {
        return vec3(0.0);
    }
    float pdf_solid_angle = light_pdf_solid_angle(pick_pmf, d2, light, cos_l);
    float weight = params.estimator == ESTIMATOR_MIS ? power_heuristic(pdf_solid_angle, cosine_hemisphere_pdf(cos_s)) : 1.0;
    return albedo * FRAC_1_PI * le * (cos_s * weight / pdf_solid_angle);
}

// The MIS weight of the emission of triangle tri at light_p, hit by a bounce
// in unit direction dir from from_p drawn with pdf_bounce (1 where NEE at
// from_p cannot draw that point).
float emitter_hit_weight(uint tri, vec3 from_p, vec3 light_p, vec3 dir, float pdf_bounce) {
    uint li;
    if (!light_of_tri(tri, li)) {
        return 1.0;
    }
    Light light = lights[li];
    float cos_l = abs(dot(light.normal, dir));
    if (!(cos_l > 0.0)) {
        return 1.0;
    }
    float pick_pmf = SKIP_LIGHT_CDF ? 1.0 : lights_pmf(params.light_pick, from_p, li);
    vec3 d = light_p - from_p;
    return power_heuristic(pdf_bounce, light_pdf_solid_angle(pick_pmf, dot(d, d), light, cos_l));
}

vec3 trace_path(uint x, uint y, uint sample_index, inout RayCounts counts) {
    uint pixel = y * params.width + x;
    Rng rng = Rng(pixel, sample_index, params.seed, params.sampler_kind);
    Ray ray = camera_ray(x, y, rng);
    counts.camera++;
    vec3 beta = vec3(1.0);
    vec3 radiance = vec3(0.0);
    bool nee = !SKIP_NEE && params.estimator != ESTIMATOR_NAIVE && params.light_count > 0u;
    bool mis = nee && params.estimator == ESTIMATOR_MIS;
    // With NEE alone and no sky, a hit after the last vertex adds nothing.
    bool last_useful = SKIP_LAST_BOUNCE && nee && !mis && (SKIP_SKY || params.has_sky == 0u);
    uint bounce = 0u;
    // The triangle the current ray left from (none for the camera ray).
    uint from_tri = 0xffffffffu;
    // The vertex the current ray left from and its direction's pdf (MIS).
    vec3 from_p = vec3(0.0);
    float pdf_bounce = 0.0;
    while (true) {
        Hit hit;
        if (!trace_closest(ray, hit)) {
            if (!SKIP_SKY && params.has_sky != 0u) {
                radiance += beta * params.sky;
            }
            break;
        }
        if (hit.tri == from_tri) {
            counts.self_hits++;
        }
        uint tri = hit.tri;
        vec3 ng = triangle_normal(tri);
        bool front = dot(ng, ray.dir) < 0.0;
        Material mat = materials[tri_material[tri]];
        bool last = bounce + 1u >= params.max_depth;
        bool emits = !SKIP_HIT_EMISSION && (bounce == 0u || !nee || mis) && (front || mat.double_sided != 0u);
        Shading s = shade(tri, hit.b1, hit.b2, !last, emits);
        uvec3 vi = uvec3(indices[3u * tri], indices[3u * tri + 1u], indices[3u * tri + 2u]);
        vec3 p0 = position(vi.x);
        vec3 p1 = position(vi.y);
        vec3 p2 = position(vi.z);
        vec3 hit_p = surface_point(p0, p1, p2, hit.b1, hit.b2);
        if (mis && bounce > 0u && s.emission != vec3(0.0)) {
            radiance += beta * s.emission * emitter_hit_weight(tri, from_p, hit_p, ray.dir, pdf_bounce);
        } else {
            radiance += beta * s.emission;
        }
        if (last || (SKIP_ZERO_THROUGHPUT && s.albedo == vec3(0.0))) {
            break;
        }
        vec3 n = front ? ng : -ng;
        // Rays leave from the hit point kept off the edges and lifted off the
        // plane by error bounds (no epsilon in t).
        vec4 errors = tri_errors[tri];
        vec3 spawn_p = spawn_point(p0, p1, p2, hit.b1, hit.b2, errors);
        vec3 origin = offset_ray_origin(spawn_p, errors.x, n);
        // This vertex's values. The CPU twin draws the next vertex's here
        // already, for its out-of-order core to overlap; a GPU hides that
        // latency by running other invocations.
        float u[DIM_PER_BOUNCE];
        rng_vertex(rng, bounce, u);
        if (nee) {
            radiance += beta * sample_direct(u, tri, hit_p, origin, n, s.albedo, counts);
            if (last_useful && bounce + 2u >= params.max_depth) {
                break;
            }
        }
        vec3 t, b;
        frame_from_normal(n, t, b);
        vec3 local = cosine_hemisphere(u[DIM_BSDF_U], u[DIM_BSDF_V]);
        vec3 dir = t * local.x + b * local.y + n * local.z;
        beta *= s.albedo;
        if (bounce + 1u >= RR_START_BOUNCE) {
            float survive = min(max(max(beta.x, beta.y), beta.z), 1.0);
            if (survive < 1.0) {
                if (u[DIM_ROULETTE] >= survive) {
                    break;
                }
                beta /= survive;
            }
        }
        ray.origin = origin;
        ray.dir = dir;
        ray.t_max = uintBitsToFloat(0x7f800000u);
        counts.bounce++;
        bounce++;
        from_tri = tri;
        from_p = hit_p;
        pdf_bounce = cosine_hemisphere_pdf(local.z);
    }
    return radiance;
}

#endif
