// Twin of src/sampling/warp.rs and the CDF search of src/sampling/distribution.rs.
#ifndef HEMI_SAMPLING_GLSL
#define HEMI_SAMPLING_GLSL

const float PI = 3.14159265358979323846;
const float FRAC_1_PI = 0.318309886183790671538;

// (sin 2πr, cos 2πr) for r in [0, 1]: the nearest quarter turn and Taylor
// polynomials on [-π/4, π/4], as in warp.rs.
vec2 sin_cos_turns(float r) {
    float four_r = 4.0 * r;
    float q = floor(four_r + 0.5);
    float x = (four_r - q) * (0.5 * PI);
    float x2 = x * x;
    float s = x * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362880.0)))));
    float c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0 + x2 * (-1.0 / 3628800.0)))));
    uint quarter = uint(int(q)) & 3u;
    vec2 sc = (quarter & 1u) == 0u ? vec2(s, c) : vec2(c, -s);
    return (quarter & 2u) == 0u ? sc : -sc;
}

// Cosine-weighted direction on +Z (pdf cosθ/π).
vec3 cosine_hemisphere(float r1, float r2) {
    float sin_theta = sqrt(max(1.0 - r2, 0.0));
    vec2 sc = sin_cos_turns(r1);
    return vec3(sc.y * sin_theta, sc.x * sin_theta, sqrt(r2));
}

float cosine_hemisphere_pdf(float cos_theta) {
    return max(cos_theta, 0.0) * FRAC_1_PI;
}

// Orthonormal (t, b) with t × b = n (Duff et al., JCGT 2017).
void frame_from_normal(vec3 n, out vec3 t, out vec3 b) {
    float sign_z = n.z >= 0.0 ? 1.0 : -1.0;
    // copysign(1, -0.0) is -1: keep Rust's sign for a negative zero.
    if (n.z == 0.0 && floatBitsToUint(n.z) != 0u) {
        sign_z = -1.0;
    }
    float a = -1.0 / (sign_z + n.z);
    float bb = n.x * n.y * a;
    t = vec3(1.0 + sign_z * n.x * n.x * a, sign_z * bb, -sign_z * n.x);
    b = vec3(bb, sign_z + n.y * n.y * a, -n.y);
}

// Uniform barycentrics (b1, b2) by folding the unit square.
vec2 uniform_triangle(float u, float v) {
    return u + v > 1.0 ? vec2(1.0 - u, 1.0 - v) : vec2(u, v);
}

// power_heuristic: the MIS weight f²/(f² + g²), as 1/(1 + (g/f)²); 0.5 where
// the two cannot be told apart. Never a division by zero.
float power_heuristic(float pdf_f, float pdf_g) {
    if (!(pdf_f > 0.0)) {
        return pdf_g > 0.0 ? 0.0 : 0.5;
    }
    float r = pdf_g / pdf_f;
    if (isnan(r)) {
        return 0.5;
    }
    return 1.0 / (1.0 + r * r);
}

#endif
