// Twin of shaders/trace_bvh.glsl through GL_EXT_ray_query: the same
// trace_closest/trace_occluded signatures over the hardware acceleration
// structure (src/vk/accel.rs), so every line of shading is shared. The
// structure holds the triangles in BVH leaf order, so tri_order maps the
// primitive index to the scene's triangle; the barycentrics follow the same
// (b1, b2) convention as the BVH path.
#ifndef HEMI_TRACE_RQ_GLSL
#define HEMI_TRACE_RQ_GLSL

#extension GL_EXT_ray_query : require

layout(set = 0, binding = B_TLAS) uniform accelerationStructureEXT tlas;

struct Hit {
    float t;
    uint tri;
    float b1;
    float b2;
};

// Ray query needs a finite t_max; the largest float stands in for ∞.
float rq_t_max(float t) {
    return min(t, 3.4028235e38);
}

bool trace_closest(Ray ray, out Hit hit) {
    rayQueryEXT q;
    // Geometry is opaque (no any-hit shaders): candidates are confirmed by the traversal.
    rayQueryInitializeEXT(q, tlas, gl_RayFlagsOpaqueEXT, 0xFF, ray.origin, 0.0, ray.dir, rq_t_max(ray.t_max));
    while (rayQueryProceedEXT(q)) {
    }
    if (rayQueryGetIntersectionTypeEXT(q, true) != gl_RayQueryCommittedIntersectionTriangleEXT) {
        return false;
    }
    hit.t = rayQueryGetIntersectionTEXT(q, true);
    hit.tri = tri_order[uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true))];
    vec2 b = rayQueryGetIntersectionBarycentricsEXT(q, true);
    hit.b1 = b.x;
    hit.b2 = b.y;
    return true;
}

bool trace_occluder(Ray ray, out uint blocker) {
    rayQueryEXT q;
    // Shadow rays only ask whether anything is in the way: stop at the first hit.
    rayQueryInitializeEXT(q, tlas, gl_RayFlagsOpaqueEXT | gl_RayFlagsTerminateOnFirstHitEXT, 0xFF,
                          ray.origin, 0.0, ray.dir, rq_t_max(ray.t_max));
    while (rayQueryProceedEXT(q)) {
    }
    if (rayQueryGetIntersectionTypeEXT(q, true) != gl_RayQueryCommittedIntersectionTriangleEXT) {
        return false;
    }
    blocker = tri_order[uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true))];
    return true;
}

bool trace_occluded(Ray ray) {
    uint blocker;
    return trace_occluder(ray, blocker);
}

#endif
