// Twin of src/lights.rs: picking one light (uniform, by power through the CDF,
// or by estimated contribution, clustered above MAX_CANDIDATES lights) and a
// uniform point on it. The CDFs and pmfs are the CPU's, uploaded as computed.
#ifndef HEMI_LIGHTS_GLSL
#define HEMI_LIGHTS_GLSL

float luminance(vec3 c) {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

// Distribution1D::find over cdf[offset .. offset + n]: the last bin whose CDF
// entry is ≤ u, so that zero-weight bins (repeated entries) are never chosen.
#define CDF_FIND(CDF, OFFSET, N, U, RESULT)                 \
    {                                                       \
        uint lo_ = 0u;                                      \
        uint hi_ = (N);                                     \
        while (lo_ < hi_) {                                 \
            uint mid_ = (lo_ + hi_) / 2u;                   \
            if (CDF[(OFFSET) + mid_] <= (U)) {              \
                lo_ = mid_ + 1u;                            \
            } else {                                        \
                hi_ = mid_;                                 \
            }                                               \
        }                                                   \
        RESULT = lo_ > 0u ? lo_ - 1u : 0u;                  \
    }

// Distribution1D::sample_discrete's remapped u for bin i.
float remap_in_bin(float u, float lo, float hi) {
    return hi > lo ? clamp((u - lo) / (hi - lo), 0.0, 1.0 - 1.1920929e-7 / 2.0) : 0.0;
}

float light_potential(Light l, vec3 p) {
    vec3 d = l.centroid_pos - p;
    float d2 = max(dot(d, d), 1e-30);
    float cos_l = -dot(l.normal, d) / sqrt(d2);
    if (l.double_sided != 0u) {
        cos_l = abs(cos_l);
    }
    if (!(cos_l > 0.0)) {
        return 0.0;
    }
    float solid_angle = min(l.area * cos_l / d2, 2.0 * PI);
    return l.luminance * solid_angle;
}

// pick_running_sum: bin of u·total in a running sum, its probability and the
// rescaled u. Returns false when the total is zero or not finite.
bool pick_running_sum(float sums[MAX_CANDIDATES], uint n, float u,
                      out uint index, out float pmf, out float rescaled) {
    float total = sums[n - 1u];
    if (!(total > 0.0) || isinf(total) || isnan(total)) {
        return false;
    }
    float target_sum = u * total;
    uint i = 0u;
    while (i < n && sums[i] <= target_sum) {
        i++;
    }
    i = min(i, n - 1u);
    float prev = i == 0u ? 0.0 : sums[i - 1u];
    float width = sums[i] - prev;
    rescaled = width > 0.0 ? clamp((target_sum - prev) / width, 0.0, 1.0 - 1.1920929e-7 / 2.0) : 0.0;
    index = i;
    pmf = width / total;
    return true;
}

// LightList::contribution_sums: the running sum of the lights' potentials.
void contribution_sums(vec3 p, out float sums[MAX_CANDIDATES]) {
    float total = 0.0;
    for (uint i = 0u; i < params.light_count; i++) {
        total += light_potential(lights[i], p);
        sums[i] = total;
    }
}

// LightList::cluster_sums: the running sum of the clusters' weights.
void cluster_sums(vec3 p, out float sums[MAX_CANDIDATES]) {
    float total = 0.0;
    for (uint k = 0u; k < params.cluster_count; k++) {
        vec3 d = clusters[k].center - p;
        total += clusters[k].power / max(max(dot(d, d), clusters[k].radius2), 1e-30);
        sums[k] = total;
    }
}

// running_sum_pmf: the pmf with which pick_running_sum over sums[0..n] returns bin i.
float running_sum_pmf(float sums[MAX_CANDIDATES], uint n, uint i) {
    float total = sums[n - 1u];
    if (!(total > 0.0) || isinf(total)) {
        return 0.0;
    }
    float prev = i == 0u ? 0.0 : sums[i - 1u];
    return (sums[i] - prev) / total;
}

bool lights_pick(uint mode, vec3 p, float u, out uint index, out float pmf) {
    uint n = params.light_count;
    if (n == 0u) {
        return false;
    }
    if (mode == PICK_UNIFORM) {
        index = min(uint(u * float(n)), n - 1u);
        pmf = 1.0 / float(n);
        return true;
    }
    if (mode == PICK_POWER) {
        CDF_FIND(light_cdf, 0u, n, u, index);
        pmf = light_pmf[index];
        return true;
    }
    float sums[MAX_CANDIDATES];
    float rescaled;
    if (params.cluster_count == 0u) {
        contribution_sums(p, sums);
        return pick_running_sum(sums, n, u, index, pmf, rescaled);
    }
    cluster_sums(p, sums);
    uint k;
    float pk;
    if (!pick_running_sum(sums, params.cluster_count, u, k, pk, rescaled)) {
        return false;
    }
    Cluster c = clusters[k];
    uint j;
    CDF_FIND(cluster_cdf, c.cdf_offset, c.count, rescaled, j);
    index = cluster_order[c.first + j];
    pmf = pk * cluster_pmf[c.first + j];
    return true;
}

// LightList::light_of_tri: the light made of triangle tri, if it is one
// (lights are in triangle order).
bool light_of_tri(uint tri, out uint index) {
    uint lo = 0u;
    uint hi = params.light_count;
    while (lo < hi) {
        uint mid = (lo + hi) / 2u;
        uint t = lights[mid].tri;
        if (t == tri) {
            index = mid;
            return true;
        }
        if (t < tri) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return false;
}

// LightList::pmf: the probability that lights_pick at p returns light i.
float lights_pmf(uint mode, vec3 p, uint i) {
    uint n = params.light_count;
    if (mode == PICK_UNIFORM) {
        return 1.0 / float(n);
    }
    if (mode == PICK_POWER) {
        return light_pmf[i];
    }
    float sums[MAX_CANDIDATES];
    if (params.cluster_count == 0u) {
        contribution_sums(p, sums);
        return running_sum_pmf(sums, n, i);
    }
    uint slot = lights[i].slot;
    for (uint k = 0u; k < params.cluster_count; k++) {
        if (slot >= clusters[k].first && slot < clusters[k].first + clusters[k].count) {
            cluster_sums(p, sums);
            return running_sum_pmf(sums, params.cluster_count, k) * cluster_pmf[slot];
        }
    }
    return 0.0;
}

// A uniform point on light i and its barycentrics.
vec3 lights_sample_point(uint i, float u, float v, out vec2 b) {
    Light l = lights[i];
    b = uniform_triangle(u, v);
    return l.p0 + b.x * l.e1 + b.y * l.e2;
}

#endif
