// Twin of src/scene/texture.rs: bilinear (or nearest) lookup of linear RGBA
// texels with the glTF wrap modes, and the KHR_texture_transform matrix.
#ifndef HEMI_TEXTURE_GLSL
#define HEMI_TEXTURE_GLSL

float texture_reduce(float c, uint mode) {
    return mode == WRAP_CLAMP ? clamp(c, -1.0, 2.0) : c - 2.0 * floor(0.5 * c);
}

// i.rem_euclid(n); GLSL leaves % undefined for negative operands.
int rem_euclid(int i, int n) {
    return i >= 0 ? i % n : n - 1 - ((-i - 1) % n);
}

int texture_wrap(int i, uint n_u, uint mode) {
    int n = int(n_u);
    if (i >= 0 && i < n) {
        return i;
    }
    if (mode == WRAP_REPEAT) {
        return rem_euclid(i, n);
    }
    if (mode == WRAP_CLAMP) {
        return clamp(i, 0, n - 1);
    }
    int p = rem_euclid(i, 2 * n);
    return p < n ? p : 2 * n - 1 - p;
}

vec4 texel(Texture t, int x, int y) {
    int xi = texture_wrap(x, t.width, t.flags & 3u);
    int yi = texture_wrap(y, t.height, (t.flags >> 2u) & 3u);
    return texels[t.offset + uint(yi) * t.width + uint(xi)];
}

vec4 texture_sample(uint index, vec2 uv) {
    Texture t = textures[index];
    if (any(isinf(uv)) || any(isnan(uv))) {
        return texel(t, 0, 0);
    }
    float u = texture_reduce(uv.x, t.flags & 3u) * float(t.width);
    float v = texture_reduce(uv.y, (t.flags >> 2u) & 3u) * float(t.height);
    if ((t.flags & TEX_NEAREST) != 0u) {
        return texel(t, int(floor(u)), int(floor(v)));
    }
    float fx = u - 0.5;
    float fy = v - 0.5;
    float x0 = floor(fx);
    float y0 = floor(fy);
    float tx = fx - x0;
    float ty = fy - y0;
    int xi = int(x0);
    int yi = int(y0);
    // glam's lerp, a·(1 − s) + b·s, rather than GLSL's mix, whose form is unspecified.
    vec4 a = texel(t, xi, yi) * (1.0 - tx) + texel(t, xi + 1, yi) * tx;
    vec4 b = texel(t, xi, yi + 1) * (1.0 - tx) + texel(t, xi + 1, yi + 1) * tx;
    return a * (1.0 - ty) + b * ty;
}

vec2 texref_transform(TexRef r, vec2 uv) {
    return vec2(r.row0.x * uv.x + r.row0.y * uv.y + r.row0.z,
                r.row1.x * uv.x + r.row1.y * uv.y + r.row1.z);
}

#endif
