//! Triangle meshes and model point sets: OBJ (`textured.obj`) and PLY (`nontextured.ply`).
//!
//! PLY goes through `ply-rs-bw`. OBJ is parsed here: only `v` and `f` records matter for geometry,
//! and a dozen lines cover them (faces with `v/vt/vn` forms and polygons, fan-triangulated).

use std::io::{BufWriter, Write};
use std::path::Path;

use mmgrasp_geometry::{Point3, Vector3};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType,
    ScalarType,
};
use ply_rs_bw::writer::Writer;
use rand::{Rng, SeedableRng};

use crate::error::DataError;

/// A triangle mesh in the object frame, m.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices (counter-clockwise seen from outside).
    pub faces: Vec<[u32; 3]>,
}

impl TriMesh {
    /// An axis-aligned box centred at the origin with half extents `half` (12 outward-facing triangles).
    pub fn cuboid(half: Vector3<f64>) -> Self {
        let vertices = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { -half.x } else { half.x },
                    if i & 2 == 0 { -half.y } else { half.y },
                    if i & 4 == 0 { -half.z } else { half.z },
                )
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let faces = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Self { vertices, faces }
    }

    /// Surface area of each triangle, m².
    pub fn face_areas(&self) -> Vec<f64> {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| self.vertices[i as usize]);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .collect()
    }

    /// `n` points uniformly distributed over the surface (area-weighted triangles, uniform barycentric
    /// coordinates), drawn from `seed`.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Vec<Point3<f64>> {
        let areas = self.face_areas();
        let total: f64 = areas.iter().sum();
        if self.faces.is_empty() || total <= 0.0 {
            return Vec::new();
        }
        let mut cumulative = Vec::with_capacity(areas.len());
        let mut acc = 0.0;
        for a in &areas {
            acc += a / total;
            cumulative.push(acc);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let r: f64 = rng.random();
                let f = cumulative
                    .partition_point(|&c| c < r)
                    .min(self.faces.len() - 1);
                let [a, b, c] = self.faces[f].map(|i| self.vertices[i as usize]);
                let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                a + u * (b - a) + v * (c - a)
            })
            .collect()
    }

    /// Checks indices and finiteness; `path` names the source in errors.
    pub fn validate(&self, path: &Path) -> Result<(), DataError> {
        if let Some(i) = self
            .vertices
            .iter()
            .position(|v| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(DataError::format(path, format!("vertex {i} is not finite")));
        }
        let n = self.vertices.len() as u32;
        if let Some(i) = self.faces.iter().position(|f| f.iter().any(|&v| v >= n)) {
            return Err(DataError::format(
                path,
                format!("face {i} indexes past the {n} vertices"),
            ));
        }
        Ok(())
    }
}

/// Reads an OBJ mesh (`v x y z`, `f a b c …` with 1-based or negative indices).
pub fn read_obj(path: &Path) -> Result<TriMesh, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut mesh = TriMesh::default();
    for (n, line) in text.lines().enumerate() {
        let bad = |m: &str| DataError::format(path, format!("line {}: {m}: {line:?}", n + 1));
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it
                    .take(3)
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|_| bad("bad vertex"))?;
                if c.len() != 3 {
                    return Err(bad("vertex needs 3 coordinates"));
                }
                mesh.vertices.push(Point3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let nv = mesh.vertices.len() as i64;
                let idx: Vec<u32> = it
                    .map(|t| {
                        let i: i64 = t
                            .split('/')
                            .next()
                            .unwrap_or("")
                            .parse()
                            .map_err(|_| bad("bad face index"))?;
                        let i = if i < 0 { nv + i } else { i - 1 };
                        u32::try_from(i).map_err(|_| bad("face index out of range"))
                    })
                    .collect::<Result<_, _>>()?;
                if idx.len() < 3 {
                    return Err(bad("face needs at least 3 vertices"));
                }
                for k in 1..idx.len() - 1 {
                    mesh.faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    mesh.validate(path)?;
    Ok(mesh)
}

/// Reads an STL mesh (binary or ASCII); coincident vertices are merged.
pub fn read_stl(path: &Path) -> Result<TriMesh, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let mut tris: Vec<[Point3<f64>; 3]> = Vec::new();
    let binary_len = |n: usize| 84 + 50 * n;
    let is_binary = bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        binary_len(n) == bytes.len()
    };
    if is_binary {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        for t in 0..n {
            let rec = &bytes[84 + 50 * t..84 + 50 * t + 50];
            let f = |k: usize| {
                f64::from(f32::from_le_bytes([
                    rec[k],
                    rec[k + 1],
                    rec[k + 2],
                    rec[k + 3],
                ]))
            };
            tris.push(
                [0, 1, 2].map(|v| Point3::new(f(12 + 12 * v), f(16 + 12 * v), f(20 + 12 * v))),
            );
        }
    } else {
        let text = String::from_utf8_lossy(&bytes);
        if !text.trim_start().starts_with("solid") {
            return Err(DataError::format(
                path,
                "neither a binary STL (size does not match its triangle count) nor an ASCII one",
            ));
        }
        let mut verts = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let mut it = line.split_whitespace();
            if it.next() == Some("vertex") {
                let c: Vec<f64> = it.map(str::parse).collect::<Result<_, _>>().map_err(|_| {
                    DataError::format(path, format!("line {}: bad vertex {line:?}", n + 1))
                })?;
                if c.len() != 3 {
                    return Err(DataError::format(
                        path,
                        format!("line {}: vertex needs 3 coordinates", n + 1),
                    ));
                }
                verts.push(Point3::new(c[0], c[1], c[2]));
            }
        }
        if verts.len() % 3 != 0 {
            return Err(DataError::format(
                path,
                format!(
                    "{} vertices is not a whole number of triangles",
                    verts.len()
                ),
            ));
        }
        tris.extend(verts.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
    }
    let mut mesh = TriMesh::default();
    let mut index: std::collections::HashMap<[u64; 3], u32> = std::collections::HashMap::new();
    for t in &tris {
        let f = t.map(|p| {
            *index
                .entry([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
                .or_insert_with(|| {
                    mesh.vertices.push(p);
                    (mesh.vertices.len() - 1) as u32
                })
        });
        mesh.faces.push(f);
    }
    mesh.validate(path)?;
    Ok(mesh)
}

/// Reads a mesh by extension: `.obj`, `.ply` or `.stl`.
pub fn read_mesh(path: &Path) -> Result<TriMesh, DataError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("obj") => read_obj(path),
        Some("ply") => read_ply(path),
        Some("stl") => read_stl(path),
        other => Err(DataError::format(
            path,
            format!("unknown mesh format {other:?}: expected .obj, .ply or .stl"),
        )),
    }
}

/// Writes an OBJ mesh.
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<(), DataError> {
    let io = |e| DataError::io(path, e);
    let mut w = BufWriter::new(std::fs::File::create(path).map_err(io)?);
    for v in &mesh.vertices {
        writeln!(w, "v {:.8} {:.8} {:.8}", v.x, v.y, v.z).map_err(io)?;
    }
    for f in &mesh.faces {
        writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1).map_err(io)?;
    }
    w.flush().map_err(io)
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Float(v) => f64::from(v),
        Property::Double(v) => v,
        Property::Char(v) => f64::from(v),
        Property::UChar(v) => f64::from(v),
        Property::Short(v) => f64::from(v),
        Property::UShort(v) => f64::from(v),
        Property::Int(v) => f64::from(v),
        Property::UInt(v) => f64::from(v),
        _ => return None,
    })
}

/// Reads a PLY mesh or point cloud (ASCII or binary): vertices, and faces when present.
pub fn read_ply(path: &Path) -> Result<TriMesh, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let (mesh, _) = parse_ply(&bytes).map_err(|m| DataError::format(path, m))?;
    mesh.validate(path)?;
    Ok(mesh)
}

/// One RGB colour per vertex.
pub type VertexColours = Vec<[u8; 3]>;

/// Parses PLY bytes (ASCII or binary): the vertices, faces when present, and per-vertex colours
/// when the vertices carry `red`, `green`, `blue`. The mesh is not validated (a point cloud's
/// vertices may be NaN; the caller decides).
pub fn parse_ply(bytes: &[u8]) -> Result<(TriMesh, Option<VertexColours>), String> {
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| format!("not a PLY file: {e}"))?;
    let vertices = ply.payload.get("vertex").ok_or("no vertex element")?;
    let mut mesh = TriMesh::default();
    let has_colour = vertices
        .first()
        .is_some_and(|v| ["red", "green", "blue"].iter().all(|k| v.contains_key(*k)));
    let mut colours = has_colour.then(|| Vec::with_capacity(vertices.len()));
    for (i, v) in vertices.iter().enumerate() {
        let c = |k: &str| {
            v.get(k)
                .and_then(scalar)
                .ok_or_else(|| format!("vertex {i} lacks a numeric {k}"))
        };
        mesh.vertices.push(Point3::new(c("x")?, c("y")?, c("z")?));
        if let Some(colours) = colours.as_mut() {
            let byte = |k: &str| c(k).map(|x| x.clamp(0.0, 255.0) as u8);
            colours.push([byte("red")?, byte("green")?, byte("blue")?]);
        }
    }
    for (i, f) in ply.payload.get("face").into_iter().flatten().enumerate() {
        let list = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(|p| p.to_u32_list())
            .ok_or_else(|| format!("face {i} has no vertex_indices list"))?;
        for k in 1..list.len().saturating_sub(1) {
            mesh.faces.push([list[0], list[k], list[k + 1]]);
        }
    }
    Ok((mesh, colours))
}

/// Writes a binary little-endian PLY with double vertices and, if any, triangle faces.
pub fn write_ply(path: &Path, mesh: &TriMesh) -> Result<(), DataError> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    let mut vdef = ElementDef::new("vertex".to_string());
    for k in ["x", "y", "z"] {
        vdef.properties.add(PropertyDef::new(
            k.to_string(),
            PropertyType::Scalar(ScalarType::Double),
        ));
    }
    ply.header.elements.add(vdef);
    let mut verts = Vec::with_capacity(mesh.vertices.len());
    for v in &mesh.vertices {
        let mut e = DefaultElement::new();
        e.insert("x".into(), Property::Double(v.x));
        e.insert("y".into(), Property::Double(v.y));
        e.insert("z".into(), Property::Double(v.z));
        verts.push(e);
    }
    ply.payload.insert("vertex".into(), verts);
    if !mesh.faces.is_empty() {
        let mut fdef = ElementDef::new("face".to_string());
        fdef.properties.add(PropertyDef::new(
            "vertex_indices".to_string(),
            PropertyType::List(ScalarType::UChar, ScalarType::UInt),
        ));
        ply.header.elements.add(fdef);
        let faces = mesh
            .faces
            .iter()
            .map(|f| {
                let mut e = DefaultElement::new();
                e.insert("vertex_indices".into(), Property::ListUInt(f.to_vec()));
                e
            })
            .collect();
        ply.payload.insert("face".into(), faces);
    }
    let io = |e| DataError::io(path, e);
    let mut w = BufWriter::new(std::fs::File::create(path).map_err(io)?);
    Writer::new().write_ply(&mut w, &mut ply).map_err(io)?;
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> TriMesh {
        TriMesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.1, 0.0, 0.0),
                Point3::new(0.0, 0.1, 0.0),
                Point3::new(0.0, 0.0, 0.1),
            ],
            faces: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn cuboid_faces_point_outward_and_samples_lie_on_it() {
        let h = Vector3::new(0.03, 0.02, 0.05);
        let m = TriMesh::cuboid(h);
        for f in &m.faces {
            let [a, b, c] = f.map(|i| m.vertices[i as usize]);
            let n = (b - a).cross(&(c - a));
            let centroid = (a.coords + b.coords + c.coords) / 3.0;
            assert!(n.dot(&centroid) > 0.0, "inward face {f:?}");
        }
        let area: f64 = m.face_areas().iter().sum();
        assert!((area - 8.0 * (h.x * h.y + h.y * h.z + h.x * h.z)).abs() < 1e-12);
        for p in m.sample_surface(500, 1) {
            let q = p.coords.abs() - h;
            assert!(q.max().abs() < 1e-12, "{p} off the surface");
        }
        assert_eq!(m.sample_surface(10, 4), m.sample_surface(10, 4));
    }

    #[test]
    fn obj_and_ply_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (o, p) = (dir.path().join("m.obj"), dir.path().join("m.ply"));
        write_obj(&o, &tetra()).unwrap();
        write_ply(&p, &tetra()).unwrap();
        assert_eq!(read_obj(&o).unwrap(), tetra());
        assert_eq!(read_ply(&p).unwrap(), tetra());
    }

    #[test]
    fn stl_binary_and_ascii() {
        let dir = tempfile::tempdir().unwrap();
        let m = tetra();
        let mut bin = vec![0u8; 80];
        bin.extend((m.faces.len() as u32).to_le_bytes());
        let mut ascii = String::from("solid t\n");
        for f in &m.faces {
            bin.extend([0u8; 12]);
            ascii += "facet normal 0 0 0\nouter loop\n";
            for &v in f {
                let p = m.vertices[v as usize];
                for c in [p.x, p.y, p.z] {
                    bin.extend((c as f32).to_le_bytes());
                }
                ascii += &format!("vertex {} {} {}\n", p.x, p.y, p.z);
            }
            bin.extend([0u8; 2]);
            ascii += "endloop\nendfacet\n";
        }
        let (b, a) = (dir.path().join("b.stl"), dir.path().join("a.stl"));
        std::fs::write(&b, &bin).unwrap();
        std::fs::write(&a, ascii).unwrap();
        for p in [&b, &a] {
            let back = read_mesh(p).unwrap();
            assert_eq!(back.faces.len(), 4);
            assert_eq!(back.vertices.len(), 4, "vertices merged");
        }
        std::fs::write(&b, &bin[..100]).unwrap();
        assert!(read_mesh(&b)
            .unwrap_err()
            .to_string()
            .contains("neither a binary STL"));
        assert!(read_mesh(&dir.path().join("x.step"))
            .unwrap_err()
            .to_string()
            .contains("unknown mesh format"));
    }

    #[test]
    fn obj_polygons_and_slashes() {
        let dir = tempfile::tempdir().unwrap();
        let o = dir.path().join("q.obj");
        std::fs::write(
            &o,
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2/2/2 3/3/3 -1\n",
        )
        .unwrap();
        assert_eq!(read_obj(&o).unwrap().faces, vec![[0, 1, 2], [0, 2, 3]]);
        std::fs::write(&o, "v 0 0 0\nf 1 2 3\n").unwrap();
        let err = read_obj(&o).unwrap_err().to_string();
        assert!(err.contains("face 0 indexes past"), "{err}");
        std::fs::write(&o, "v 0 zero 0\n").unwrap();
        assert!(read_obj(&o).unwrap_err().to_string().contains("line 1"));
    }

    #[test]
    fn corrupt_ply_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.ply");
        std::fs::write(
            &p,
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n",
        )
        .unwrap();
        let err = read_ply(&p).unwrap_err().to_string();
        assert!(err.contains("bad.ply"), "{err}");
    }
}
