//! Mesh writers (OBJ, PLY), the PLY reader, and the topology checks.

use std::path::Path;
use tetralod::mesh::topology::{
    boundary_edges_off_box, canonical_triangles, duplicate_positions, edge_report,
    orientation_agrees_with_normals, EdgeReport,
};
use tetralod::mesh::{obj, ply, write_mesh};
use tetralod::{Error, Mesh};

// ---------------------------------------------------------------------------
// Hand-built meshes

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|c| c / l)
}

/// Normals pointing away from `center`.
fn radial_normals(positions: &[[f32; 3]], center: [f32; 3]) -> Vec<[f32; 3]> {
    positions
        .iter()
        .map(|p| normalize([p[0] - center[0], p[1] - center[1], p[2] - center[2]]))
        .collect()
}

/// The closed surface of the unit corner tetrahedron, outward orientation.
fn tetrahedron() -> Mesh {
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    Mesh {
        normals: radial_normals(&positions, [0.25; 3]),
        positions,
        colors: None,
        triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    }
}

/// The unit cube as 12 triangles, outward orientation.
fn cube() -> Mesh {
    let positions: Vec<[f32; 3]> = (0..8)
        .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
        .collect();
    // Each face's corners counter-clockwise seen from outside.
    let quads = [
        [0, 2, 3, 1], // z = 0
        [4, 5, 7, 6], // z = 1
        [0, 1, 5, 4], // y = 0
        [2, 6, 7, 3], // y = 1
        [0, 4, 6, 2], // x = 0
        [1, 3, 7, 5], // x = 1
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Mesh {
        normals: radial_normals(&positions, [0.5; 3]),
        positions,
        colors: None,
        triangles,
    }
}

/// The unit square in the plane z = 0, two triangles facing +z.
fn open_square() -> Mesh {
    Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        colors: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// Three triangles sharing the edge 0–1.
fn nonmanifold_fan() -> Mesh {
    Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0],
            [0.5, -1.0, 0.0],
            [0.5, 0.0, 1.0],
        ],
        normals: vec![[0.0, 0.0, 1.0]; 5],
        colors: None,
        triangles: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    }
}

/// A torus of `n × m` quads (closed, outward orientation, analytic normals).
fn torus(n: u32, m: u32) -> Mesh {
    let (big, small) = (2.0f32, 0.5f32);
    let mut mesh = Mesh::default();
    for i in 0..n {
        let u = i as f32 / n as f32 * std::f32::consts::TAU;
        for j in 0..m {
            let v = j as f32 / m as f32 * std::f32::consts::TAU;
            let normal = [u.cos() * v.cos(), u.sin() * v.cos(), v.sin()];
            let r = big + small * v.cos();
            mesh.positions
                .push([r * u.cos(), r * u.sin(), small * v.sin()]);
            mesh.normals.push(normal);
        }
    }
    let at = |i: u32, j: u32| (i % n) * m + (j % m);
    for i in 0..n {
        for j in 0..m {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            mesh.triangles.push([a, b, c]);
            mesh.triangles.push([a, c, d]);
        }
    }
    mesh
}

use tetralod::input::rng::SplitMix64 as Rng;

/// `mesh` with its vertices renumbered, its triangles reordered and each
/// triangle's starting corner changed — the same surface.
fn permuted(mesh: &Mesh, seed: u64) -> Mesh {
    let mut rng = Rng::new(seed);
    let n = mesh.positions.len();
    let mut order: Vec<usize> = (0..n).collect(); // new index -> old index
    rng.shuffle(&mut order);
    let mut new_of_old = vec![0u32; n];
    for (new, &old) in order.iter().enumerate() {
        new_of_old[old] = new as u32;
    }
    let mut triangles: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| new_of_old[i as usize]))
        .collect();
    rng.shuffle(&mut triangles);
    for (k, t) in triangles.iter_mut().enumerate() {
        t.rotate_left(k % 3);
    }
    Mesh {
        positions: order.iter().map(|&o| mesh.positions[o]).collect(),
        normals: order.iter().map(|&o| mesh.normals[o]).collect(),
        colors: mesh
            .colors
            .as_ref()
            .map(|c| order.iter().map(|&o| c[o]).collect()),
        triangles,
    }
}

/// Colours that survive the byte quantisation of PLY exactly.
fn byte_colors(n: usize) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| [i * 37 % 256, i * 101 % 256, 255 - i * 13 % 256].map(|k| k as f32 / 255.0))
        .collect()
}

/// A mesh whose coordinates exercise float formatting.
fn awkward_mesh() -> Mesh {
    let mut mesh = torus(7, 5);
    mesh.positions[0] = [0.1, -0.2, 1.0 / 3.0];
    mesh.positions[1] = [1e-7, 123456.79, -3.4e38];
    mesh.positions[2] = [1e-40, f32::MIN_POSITIVE, -0.0];
    mesh.positions[3] = [f32::MAX, f32::EPSILON, 16777217.0];
    mesh
}

fn assert_error_names(err: &Error, path: &Path, needle: &str) {
    let message = err.to_string();
    assert!(
        message.contains(&path.display().to_string()),
        "error does not name the file: {message}"
    );
    assert!(
        message.to_lowercase().contains(needle),
        "error does not mention '{needle}': {message}"
    );
}

// ---------------------------------------------------------------------------
// Topology

#[test]
fn closed_meshes_are_watertight() {
    for (name, mesh) in [
        ("tetrahedron", tetrahedron()),
        ("cube", cube()),
        ("torus", torus(64, 32)),
    ] {
        let report = edge_report(&mesh);
        assert_eq!(report, EdgeReport::default(), "{name}");
        assert!(report.is_watertight(), "{name}");
        assert_eq!(duplicate_positions(&mesh), 0, "{name}");
        assert_eq!(orientation_agrees_with_normals(&mesh), 1.0, "{name}");
        assert_eq!(
            boundary_edges_off_box(&mesh, [-10.0; 3], [10.0; 3], 1e-6),
            0,
            "{name}"
        );
    }
}

#[test]
fn open_square_has_four_boundary_edges() {
    let mesh = open_square();
    assert_eq!(
        edge_report(&mesh),
        EdgeReport {
            boundary_edges: 4,
            ..EdgeReport::default()
        }
    );
    // Inside the unit box the square's border lies on the box faces.
    assert_eq!(boundary_edges_off_box(&mesh, [0.0; 3], [1.0; 3], 1e-6), 0);
    // Only on z = 0 when the box is wider in x and y.
    assert_eq!(
        boundary_edges_off_box(&mesh, [-1.0, -1.0, 0.0], [2.0, 2.0, 1.0], 1e-6),
        0
    );
    // In a box that contains it strictly, every border edge is off the box.
    assert_eq!(boundary_edges_off_box(&mesh, [-1.0; 3], [2.0; 3], 1e-6), 4);
    // Tolerance: a box face 1e-3 away.
    let near = [-1e-3, -1e-3, -1.0];
    let far = [1.0 + 1e-3, 1.0 + 1e-3, 1.0];
    assert_eq!(boundary_edges_off_box(&mesh, near, far, 1e-4), 4);
    assert_eq!(boundary_edges_off_box(&mesh, near, far, 1e-2), 0);
    assert_eq!(orientation_agrees_with_normals(&mesh), 1.0);
}

#[test]
fn edge_between_two_different_box_faces_is_off_the_box() {
    // Each corner on a different face of the unit box.
    let mesh = Mesh {
        positions: vec![[0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0]],
        normals: vec![[1.0, 1.0, 1.0]; 3],
        colors: None,
        triangles: vec![[0, 1, 2]],
    };
    assert_eq!(edge_report(&mesh).boundary_edges, 3);
    assert_eq!(boundary_edges_off_box(&mesh, [0.0; 3], [1.0; 3], 1e-6), 3);
}

#[test]
fn flipped_triangle_is_inconsistent() {
    let mut mesh = tetrahedron();
    mesh.triangles[3] = [1, 3, 2];
    assert_eq!(
        edge_report(&mesh),
        EdgeReport {
            inconsistent_edges: 3,
            ..EdgeReport::default()
        }
    );
    assert_eq!(orientation_agrees_with_normals(&mesh), 0.75);

    // Flipping everything keeps the mesh consistent but disagrees with the
    // normals everywhere.
    let mut inside_out = tetrahedron();
    for t in &mut inside_out.triangles {
        t.swap(1, 2);
    }
    assert!(edge_report(&inside_out).is_watertight());
    assert_eq!(orientation_agrees_with_normals(&inside_out), 0.0);
}

#[test]
fn nonmanifold_fan_is_reported() {
    assert_eq!(
        edge_report(&nonmanifold_fan()),
        EdgeReport {
            boundary_edges: 6,
            nonmanifold_edges: 1,
            ..EdgeReport::default()
        }
    );
}

#[test]
fn degenerate_triangles_are_counted_and_their_edges_skipped() {
    let mut mesh = cube();
    mesh.triangles.push([0, 0, 1]);
    mesh.triangles.push([5, 6, 5]);
    mesh.triangles.push([7, 7, 7]);
    assert_eq!(
        edge_report(&mesh),
        EdgeReport {
            degenerate_triangles: 3,
            ..EdgeReport::default()
        }
    );
    assert!(!edge_report(&mesh).is_watertight());
}

#[test]
fn duplicate_positions_are_counted() {
    let mut mesh = open_square();
    assert_eq!(duplicate_positions(&mesh), 0);
    mesh.positions.push([1.0, 1.0, 0.0]);
    mesh.positions.push([-0.0, 0.0, 0.0]); // equals vertex 0 as numbers
    mesh.positions.push([1.0, 1.0, 0.0]);
    mesh.positions.push([f32::NAN, 0.0, 0.0]);
    mesh.positions.push([f32::NAN, 0.0, 0.0]);
    assert_eq!(duplicate_positions(&mesh), 3);
}

#[test]
fn canonical_triangles_ignore_order_but_not_orientation() {
    for mesh in [cube(), torus(16, 8), awkward_mesh()] {
        let shuffled = permuted(&mesh, 7);
        assert_ne!(shuffled.triangles, mesh.triangles);
        let reference = canonical_triangles(&mesh, 1e-4);
        assert_eq!(reference.len(), mesh.triangles.len());
        assert_eq!(canonical_triangles(&shuffled, 1e-4), reference);
        assert_eq!(edge_report(&shuffled), edge_report(&mesh));

        let mut flipped = shuffled.clone();
        flipped.triangles[3].swap(0, 1);
        assert_ne!(canonical_triangles(&flipped, 1e-4), reference);
    }
    // The smallest corner comes first and orientation is kept.
    let one = Mesh {
        positions: vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
        normals: vec![[0.0, 0.0, 1.0]; 3],
        colors: None,
        triangles: vec![[0, 1, 2]],
    };
    assert_eq!(
        canonical_triangles(&one, 0.5),
        vec![[[0, 0, 0], [2, 0, 0], [0, 2, 0]]]
    );
}

// ---------------------------------------------------------------------------
// OBJ

fn load_with_tobj(path: &Path) -> tobj::Mesh {
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ..Default::default()
    };
    let (models, _materials) = tobj::load_obj(path, &options).expect("tobj reads our OBJ");
    assert_eq!(models.len(), 1);
    models.into_iter().next().unwrap().mesh
}

/// Compares corner by corner: tobj renumbers vertices in order of use.
fn assert_obj_matches(mesh: &Mesh, loaded: &tobj::Mesh) {
    assert_eq!(loaded.indices.len(), 3 * mesh.triangles.len());
    let triple = |v: &[f32], i: u32| {
        [
            v[3 * i as usize],
            v[3 * i as usize + 1],
            v[3 * i as usize + 2],
        ]
    };
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for (k, &i) in tri.iter().enumerate() {
            let j = loaded.indices[3 * t + k];
            let p = triple(&loaded.positions, j);
            let expected = mesh.positions[i as usize];
            assert_eq!(
                p.map(f32::to_bits),
                expected.map(f32::to_bits),
                "position of corner {k} of triangle {t}"
            );
            assert_eq!(
                triple(&loaded.normals, j),
                mesh.normals[i as usize],
                "normal of corner {k} of triangle {t}"
            );
            match &mesh.colors {
                Some(colors) => {
                    assert_eq!(triple(&loaded.vertex_color, j), colors[i as usize])
                }
                None => assert!(loaded.vertex_color.is_empty()),
            }
        }
    }
}

#[test]
fn obj_round_trips_through_tobj() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.obj");
    let mesh = awkward_mesh();
    obj::write_obj(&path, &mesh).unwrap();

    let text = std::fs::read_to_string(&path).unwrap();
    let first = text.lines().next().unwrap();
    assert_eq!(
        first,
        format!(
            "# tetralod mesh: {} vertices, {} triangles",
            mesh.positions.len(),
            mesh.triangles.len()
        )
    );
    assert_eq!(
        text.lines().filter(|l| l.starts_with("v ")).count(),
        mesh.positions.len()
    );
    assert_eq!(
        text.lines().filter(|l| l.starts_with("vn ")).count(),
        mesh.normals.len()
    );
    assert!(text.contains("\nf 1//1 6//6 7//7\n"), "1-based v//vn faces");

    assert_obj_matches(&mesh, &load_with_tobj(&path));
}

#[test]
fn obj_round_trips_colours() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("coloured.obj");
    let mut mesh = cube();
    mesh.colors = Some(
        (0..8)
            .map(|i| [i as f32 / 7.0, 0.1 * i as f32, 1.0 - i as f32 / 3.0])
            .collect(),
    );
    write_mesh(&path, &mesh).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let v = text.lines().find(|l| l.starts_with("v ")).unwrap();
    assert_eq!(v.split_whitespace().count(), 7, "v x y z r g b: {v}");
    assert_obj_matches(&mesh, &load_with_tobj(&path));
}

#[test]
fn obj_without_normals_writes_plain_faces() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bare.obj");
    let mut mesh = open_square();
    mesh.normals.clear();
    obj::write_obj(&path, &mesh).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(!text.contains("vn "));
    assert!(text.contains("\nf 1 2 3\nf 1 3 4\n"), "{text}");
}

// ---------------------------------------------------------------------------
// PLY

#[test]
fn ply_round_trips_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for (name, mut mesh) in [
        ("plain", awkward_mesh()),
        ("coloured", awkward_mesh()),
        ("empty", Mesh::default()),
    ] {
        if name == "coloured" {
            mesh.colors = Some(byte_colors(mesh.positions.len()));
        }
        let path = dir.path().join(format!("{name}.ply"));
        write_mesh(&path, &mesh).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
        let back = ply::read_ply(&path).unwrap();
        assert_eq!(back.triangles, mesh.triangles, "{name}");
        assert_eq!(
            back.positions
                .iter()
                .map(|p| p.map(f32::to_bits))
                .collect::<Vec<_>>(),
            mesh.positions
                .iter()
                .map(|p| p.map(f32::to_bits))
                .collect::<Vec<_>>(),
            "{name}"
        );
        assert_eq!(back.normals, mesh.normals, "{name}");
        assert_eq!(back.colors, mesh.colors, "{name}");
    }
}

#[test]
fn ply_binary_size_matches_layout() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cube.ply");
    let mut mesh = cube();
    mesh.colors = Some(byte_colors(8));
    ply::write_ply(&path, &mesh).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let end = b"end_header\n";
    let body = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = std::str::from_utf8(&bytes[..body]).unwrap();
    assert!(header.contains("element vertex 8\n"));
    assert!(header.contains("property uchar red\nproperty uchar green\nproperty uchar blue\n"));
    assert!(header.contains("element face 12\nproperty list uchar int vertex_indices\n"));
    assert_eq!(bytes.len() - body, 8 * 27 + 12 * 13);
}

#[test]
fn ascii_ply_written_by_hand_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hand.ply");
    let text = "ply\r\n\
format ascii 1.0\r\n\
comment made by hand\r\n\
obj_info nothing\r\n\
element vertex 5\r\n\
property double x\r\n\
property double y\r\n\
property float z\r\n\
property uchar red\r\n\
property uchar green\r\n\
property uchar blue\r\n\
property float confidence\r\n\
element face 2\r\n\
property uchar flags\r\n\
property list uchar uint vertex_indices\r\n\
element edge 1\r\n\
property int vertex1\r\n\
property int vertex2\r\n\
end_header\r\n\
0 0 0 255 0 0 0.5\r\n\
1 0 0 0 255 0 0.5\r\n\
1 1 0 0 0 255 0.5\r\n\
0 1 0 51 102 153 0.5\r\n\
0.1 2.5e-1 -7 0 0 0 1\r\n\
0 4 0 1 2 3\r\n\
7 3 4 0 1\r\n\
0 1\r\n";
    std::fs::write(&path, text).unwrap();
    let mesh = ply::read_ply(&path).unwrap();
    assert_eq!(
        mesh.positions,
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.1, 0.25, -7.0],
        ]
    );
    // The quad becomes a fan of two triangles.
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [4, 0, 1]]);
    let colors = mesh.colors.as_ref().unwrap();
    assert_eq!(colors[0], [1.0, 0.0, 0.0]);
    assert_eq!(colors[3], [0.2, 0.4, 0.6]);
    // No normals in the file: computed from the triangles.
    assert_eq!(mesh.normals.len(), 5);
    assert_eq!(mesh.normals[2], [0.0, 0.0, 1.0]);
    for n in &mesh.normals {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-6);
    }
    assert!(mesh.validate().is_ok());
}

#[test]
fn ascii_and_binary_readers_agree() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = torus(6, 4);
    mesh.colors = Some(byte_colors(mesh.positions.len()));
    let binary = dir.path().join("t.ply");
    ply::write_ply(&binary, &mesh).unwrap();

    let mut text = String::from("ply\nformat ascii 1.0\n");
    text += &format!("element vertex {}\n", mesh.positions.len());
    text += "property float x\nproperty float y\nproperty float z\n";
    text += "property float nx\nproperty float ny\nproperty float nz\n";
    text += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    text += &format!("element face {}\n", mesh.triangles.len());
    text += "property list uchar int vertex_indices\nend_header\n";
    let colors = mesh.colors.as_ref().unwrap();
    for ((p, n), col) in mesh.positions.iter().zip(&mesh.normals).zip(colors) {
        let [x, y, z] = *p;
        let [a, b, c] = *n;
        let [r, g, bl] = col.map(|c| (c * 255.0).round() as u8);
        text += &format!("{x} {y} {z} {a} {b} {c} {r} {g} {bl}\n");
    }
    for t in &mesh.triangles {
        text += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    let ascii = dir.path().join("t_ascii.ply");
    std::fs::write(&ascii, text).unwrap();
    assert_eq!(
        ply::read_ply(&ascii).unwrap(),
        ply::read_ply(&binary).unwrap()
    );
    assert_eq!(ply::read_ply(&ascii).unwrap(), mesh);
}

#[test]
fn big_endian_ply_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("be.ply");
    let mut bytes = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\n\
property float x\nproperty float y\nproperty float z\n\
element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for p in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in p {
            bytes.extend_from_slice(&c.to_be_bytes());
        }
    }
    bytes.push(3);
    for i in [0i32, 1, 2] {
        bytes.extend_from_slice(&i.to_be_bytes());
    }
    std::fs::write(&path, bytes).unwrap();
    let mesh = ply::read_ply(&path).unwrap();
    assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    assert_eq!(mesh.normals, vec![[0.0, 0.0, 1.0]; 3]);
}

#[test]
fn truncated_binary_ply_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.ply");
    ply::write_ply(&good, &cube()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    for cut in [1, 13, 12 * 13 + 5, 12 * 13 + 8 * 24 - 1] {
        let path = dir.path().join(format!("cut{cut}.ply"));
        std::fs::write(&path, &bytes[..bytes.len() - cut]).unwrap();
        let err = ply::read_ply(&path).unwrap_err();
        assert!(matches!(err, Error::Format { .. }), "{err}");
        assert_error_names(&err, &path, "truncated");
    }
}

#[test]
fn malformed_ply_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[u8], &str); 8] = [
        ("magic.ply", b"solid cube\nfacet normal 0 0 1\n", "magic"),
        ("empty.ply", b"", "magic"),
        (
            "format.ply",
            b"ply\nformat binary_middle_endian 1.0\nelement vertex 0\nend_header\n",
            "unsupported",
        ),
        ("noend.ply", b"ply\nformat ascii 1.0\nelement vertex 1\n", "end_header"),
        (
            "novertex.ply",
            b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
            "vertex",
        ),
        (
            "index.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
0 0 0\n3 0 0 5\n",
            "vertex 5",
        ),
        (
            "number.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
property float z\nend_header\n0 zero 0\n",
            "zero",
        ),
        (
            "nan.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
property float z\nend_header\n0 nan 0\n",
            "vertex 0 has a position that is not a finite number",
        ),
    ];
    for (name, bytes, needle) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let err = ply::read_ply(&path).unwrap_err();
        assert!(matches!(err, Error::Format { .. }), "{name}: {err}");
        assert_error_names(&err, &path, needle);
    }
    let missing = dir.path().join("missing.ply");
    let err = ply::read_ply(&missing).unwrap_err();
    assert!(matches!(err, Error::Io { .. }));
    assert_error_names(&err, &missing, "");
}

// ---------------------------------------------------------------------------
// write_mesh

#[test]
fn write_mesh_rejects_unknown_extensions() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["mesh.stl", "mesh", "mesh.obj.gz"] {
        let path = dir.path().join(name);
        let err = write_mesh(&path, &cube()).unwrap_err();
        assert!(matches!(err, Error::Invalid(_)), "{err}");
        let message = err.to_string();
        assert!(message.contains(&path.display().to_string()), "{message}");
        assert!(
            message.contains(".obj") && message.contains(".ply"),
            "{message}"
        );
        assert!(!path.exists());
    }
    // Extensions are matched without regard to case.
    write_mesh(&dir.path().join("UPPER.OBJ"), &cube()).unwrap();
    write_mesh(&dir.path().join("UPPER.Ply"), &cube()).unwrap();
}

#[test]
fn inconsistent_mesh_is_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad_index = cube();
    bad_index.triangles.push([0, 1, 8]);
    let mut bad_normals = cube();
    bad_normals.normals.pop();
    let mut bad_colors = cube();
    bad_colors.colors = Some(vec![[0.0; 3]; 3]);
    for mesh in [bad_index, bad_normals, bad_colors] {
        assert!(mesh.validate().is_err());
        for name in ["x.obj", "x.ply"] {
            let path = dir.path().join(name);
            let err = write_mesh(&path, &mesh).unwrap_err();
            assert!(matches!(err, Error::Invalid(_)), "{err}");
            assert!(err.to_string().contains(&path.display().to_string()));
            assert!(!path.exists());
        }
    }
}

fn folder_entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn failed_write_leaves_the_old_file_and_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["old.obj", "old.ply"] {
        let path = dir.path().join(name);
        write_mesh(&path, &tetrahedron()).unwrap();
        let old = std::fs::read(&path).unwrap();
        write_mesh(&path, &cube()).unwrap();
        let new = std::fs::read(&path).unwrap();
        assert_ne!(new, old);

        // Block the temporary file with a folder: the write must fail and
        // leave the file as it was.
        let tmp = tetralod::store::atomic_write::temporary_name(&path);
        std::fs::create_dir(&tmp).unwrap();
        let err = write_mesh(&path, &torus(8, 4)).unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), new);
        std::fs::remove_dir(&tmp).unwrap();
    }
    // After successful writes only the targets remain.
    assert_eq!(folder_entries(dir.path()), vec!["old.obj", "old.ply"]);
}
