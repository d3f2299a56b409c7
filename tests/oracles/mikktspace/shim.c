/* A flat-array entry point to Mikkelsen's genTangSpaceDefault (mikktspace.c, unmodified), for the
 * tests' ctypes reference (tests/oracles/mikktspace_reference.py).
 *
 * The mesh is fully de-indexed: corner k of face f is vertex 3 f + k, with its own position,
 * normal and UV. That is exactly how the tests used to feed pymikktspace 0.3.0 (index list
 * 0, 1, ..., 3 F - 1), and this shim mirrors its wrapper (src/mikktspace/mikktspace_c/mikktspace.pyx
 * in its source distribution) callback for callback:
 *   - triangles only (m_getNumVerticesOfFace is always 3);
 *   - only m_setTSpaceBasic is set (m_setTSpace stays NULL), writing (tangent xyz, sign);
 *   - the output starts as zeros, pymikktspace's placeholder for any corner the library never
 *     writes (it writes every corner of every triangle when it succeeds);
 *   - float32 in, float32 out, copied without arithmetic.
 */
#include <string.h>

#include "mikktspace.h"

#if defined(_WIN32)
#define WB_EXPORT __declspec(dllexport)
#else
#define WB_EXPORT __attribute__((visibility("default")))
#endif

typedef struct {
    int n_faces;
    const float *pos; /* (F, 3, 3) */
    const float *nrm; /* (F, 3, 3) */
    const float *uv;  /* (F, 3, 2) */
    float *out;       /* (F, 3, 4) */
} WbMesh;

static const WbMesh *wb_mesh(const SMikkTSpaceContext *ctx) { return (const WbMesh *)ctx->m_pUserData; }

static int wb_num_faces(const SMikkTSpaceContext *ctx) { return wb_mesh(ctx)->n_faces; }

static int wb_num_vertices_of_face(const SMikkTSpaceContext *ctx, const int face) {
    (void)ctx;
    (void)face;
    return 3;
}

static void wb_position(const SMikkTSpaceContext *ctx, float out[], const int face, const int vert) {
    const float *p = wb_mesh(ctx)->pos + 3 * (3 * face + vert);
    out[0] = p[0];
    out[1] = p[1];
    out[2] = p[2];
}

static void wb_normal(const SMikkTSpaceContext *ctx, float out[], const int face, const int vert) {
    const float *n = wb_mesh(ctx)->nrm + 3 * (3 * face + vert);
    out[0] = n[0];
    out[1] = n[1];
    out[2] = n[2];
}

static void wb_texcoord(const SMikkTSpaceContext *ctx, float out[], const int face, const int vert) {
    const float *t = wb_mesh(ctx)->uv + 2 * (3 * face + vert);
    out[0] = t[0];
    out[1] = t[1];
}

static void wb_set_tspace_basic(const SMikkTSpaceContext *ctx, const float tangent[], const float sign,
                                const int face, const int vert) {
    float *o = wb_mesh(ctx)->out + 4 * (3 * face + vert);
    o[0] = tangent[0];
    o[1] = tangent[1];
    o[2] = tangent[2];
    o[3] = sign;
}

/* Fills out (F * 3 * 4 floats) and returns genTangSpaceDefault's result: 1 on success, 0 on
 * failure (no faces, or an allocation failed). */
WB_EXPORT int wb_gen_tangents(int n_faces, const float *pos, const float *nrm, const float *uv, float *out) {
    SMikkTSpaceInterface iface;
    SMikkTSpaceContext ctx;
    WbMesh mesh;

    if (n_faces < 0) return 0;
    memset(out, 0, sizeof(float) * 12 * (size_t)n_faces);
    mesh.n_faces = n_faces;
    mesh.pos = pos;
    mesh.nrm = nrm;
    mesh.uv = uv;
    mesh.out = out;

    memset(&iface, 0, sizeof(iface));
    iface.m_getNumFaces = wb_num_faces;
    iface.m_getNumVerticesOfFace = wb_num_vertices_of_face;
    iface.m_getPosition = wb_position;
    iface.m_getNormal = wb_normal;
    iface.m_getTexCoord = wb_texcoord;
    iface.m_setTSpaceBasic = wb_set_tspace_basic;
    iface.m_setTSpace = NULL;

    memset(&ctx, 0, sizeof(ctx));
    ctx.m_pInterface = &iface;
    ctx.m_pUserData = &mesh;
    return genTangSpaceDefault(&ctx) ? 1 : 0;
}
