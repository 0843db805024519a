// Twin of src/bvh/traverse.rs: closest hit and any hit over the CPU builder's
// flat 32-byte nodes, nearer child first, a pushed subtree dropped on pop when
// a closer hit has been found (CULL_MARGIN as on the CPU).
#ifndef HEMI_TRACE_BVH_GLSL
#define HEMI_TRACE_BVH_GLSL

const float CULL_MARGIN = 1.0 + 32.0 * 1.1920929e-7;

struct Hit {
    float t;
    uint tri;
    float b1;
    float b2;
};

float node_entry(RayPrecomp pre, uint n, float cull) {
    return slab(pre, nodes[n].min, nodes[n].max, cull);
}

void leaf_triangle(uint slot, out vec3 p0, out vec3 p1, out vec3 p2) {
    uint o = 9u * slot;
    p0 = vec3(bvh_tris[o], bvh_tris[o + 1u], bvh_tris[o + 2u]);
    p1 = vec3(bvh_tris[o + 3u], bvh_tris[o + 4u], bvh_tris[o + 5u]);
    p2 = vec3(bvh_tris[o + 6u], bvh_tris[o + 7u], bvh_tris[o + 8u]);
}

bool trace_closest(Ray ray, out Hit hit) {
    const float INF = uintBitsToFloat(0x7f800000u);
    RayPrecomp pre = ray_precomp(ray);
    float closest = ray.t_max;
    float cull = closest * CULL_MARGIN;
    if (node_entry(pre, 0u, cull) == INF) {
        return false;
    }
    bool found = false;
    uint best = 0u;
    float best_b1 = 0.0;
    float best_b2 = 0.0;
    uint stack_node[STACK_SIZE];
    float stack_t[STACK_SIZE];
    uint sp = 0u;
    uint node = 0u;
    while (true) {
        bool descend = false;
        Node nd = nodes[node];
        if (nd.count > 0u) {
            for (uint i = nd.left_first; i < nd.left_first + nd.count; i++) {
                vec3 p0, p1, p2;
                leaf_triangle(i, p0, p1, p2);
                float t, b1, b2;
                if (intersect_triangle(pre, p0, p1, p2, closest, t, b1, b2)) {
                    closest = t;
                    cull = closest * CULL_MARGIN;
                    found = true;
                    best = i;
                    best_b1 = b1;
                    best_b2 = b2;
                }
            }
        } else {
            uint c = nd.left_first;
            float ta = node_entry(pre, c, cull);
            float tb = node_entry(pre, c + 1u, cull);
            uint near_n = ta <= tb ? c : c + 1u;
            uint far_n = ta <= tb ? c + 1u : c;
            float tnear = min(ta, tb);
            float tfar = max(ta, tb);
            if (tnear < INF) {
                if (tfar < INF) {
                    stack_node[sp] = far_n;
                    stack_t[sp] = tfar;
                    sp++;
                }
                node = near_n;
                descend = true;
            }
        }
        if (descend) {
            continue;
        }
        bool popped = false;
        while (sp > 0u) {
            sp--;
            if (stack_t[sp] <= cull) {
                node = stack_node[sp];
                popped = true;
                break;
            }
        }
        if (!popped) {
            break;
        }
    }
    if (found) {
        hit.t = closest;
        hit.tri = tri_order[best];
        hit.b1 = best_b1;
        hit.b2 = best_b2;
    }
    return found;
}

// Any hit with 0 < t < t_max (not necessarily the closest); `blocker` is its
// triangle, for counting self-hits (Bvh::occluder).
bool trace_occluder(Ray ray, out uint blocker) {
    const float INF = uintBitsToFloat(0x7f800000u);
    RayPrecomp pre = ray_precomp(ray);
    float t_max = ray.t_max;
    float cull = t_max * CULL_MARGIN;
    if (node_entry(pre, 0u, cull) == INF) {
        return false;
    }
    uint stack_node[STACK_SIZE];
    uint sp = 0u;
    uint node = 0u;
    while (true) {
        Node nd = nodes[node];
        if (nd.count > 0u) {
            for (uint i = nd.left_first; i < nd.left_first + nd.count; i++) {
                vec3 p0, p1, p2;
                leaf_triangle(i, p0, p1, p2);
                float t, b1, b2;
                if (intersect_triangle(pre, p0, p1, p2, t_max, t, b1, b2)) {
                    blocker = tri_order[i];
                    return true;
                }
            }
        } else {
            uint c = nd.left_first;
            float ta = node_entry(pre, c, cull);
            float tb = node_entry(pre, c + 1u, cull);
            if (min(ta, tb) < INF) {
                uint near_n = ta <= tb ? c : c + 1u;
                uint far_n = ta <= tb ? c + 1u : c;
                if (max(ta, tb) < INF) {
                    stack_node[sp] = far_n;
                    sp++;
                }
                node = near_n;
                continue;
            }
        }
        if (sp == 0u) {
            return false;
        }
        sp--;
        node = stack_node[sp];
    }
    return false;
}

bool trace_occluded(Ray ray) {
    uint blocker;
    return trace_occluder(ray, blocker);
}

#endif
