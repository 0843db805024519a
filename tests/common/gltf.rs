//! Small glTF documents for the loader and CLI tests: one indexed triangle mesh
//! under one node, with its buffer embedded or at a given URI, and a textured
//! variant; and the path of the Khronos sample models.
#![allow(dead_code)]

use serde_json::{json, Value};
use std::path::{Path, PathBuf};

pub const SAMPLES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/assets/gltf-samples");

pub fn sample(rel: &str) -> PathBuf {
    Path::new(SAMPLES).join(rel)
}

/// A little-endian buffer holding f32 positions, then u16 indices.
pub fn buffer(positions: &[[f32; 3]], indices: &[u16]) -> Vec<u8> {
    let mut b = Vec::new();
    for p in positions.iter().flatten() {
        b.extend_from_slice(&p.to_le_bytes());
    }
    for i in indices {
        b.extend_from_slice(&i.to_le_bytes());
    }
    while b.len() % 4 != 0 {
        b.push(0);
    }
    b
}

/// One indexed triangle mesh under one node, with the buffer at `uri`.
pub fn doc(positions: &[[f32; 3]], indices: &[u16], uri: &str) -> Value {
    let pos_len = positions.len() * 12;
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "count": indices.len(), "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": pos_len},
            {"buffer": 0, "byteOffset": pos_len, "byteLength": indices.len() * 2}
        ],
        "buffers": [{"uri": uri, "byteLength": pos_len + indices.len() * 2}]
    })
}

pub const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

pub fn data_uri(bytes: &[u8]) -> String {
    use base64::Engine as _;
    format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

pub fn embedded_doc(positions: &[[f32; 3]], indices: &[u16]) -> Value {
    doc(positions, indices, &data_uri(&buffer(positions, indices)))
}

pub fn textured_doc(image_uri: &str) -> Value {
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["meshes"][0]["primitives"][0]["material"] = json!(0);
    d["materials"] = json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}},
                            "emissiveTexture": {"index": 0}, "emissiveFactor": [1, 1, 1]}]);
    d["textures"] = json!([{"source": 0, "sampler": 0}]);
    d["samplers"] = json!([{"magFilter": 9728, "wrapS": 33071}]);
    d["images"] = json!([{"uri": image_uri}]);
    d
}
