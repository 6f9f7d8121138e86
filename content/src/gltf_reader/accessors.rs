//! Typed, bounds-checked reads of accessor data out of resolved buffers: the accessor's byte
//! range (no sparse accessors, every element inside its view and buffer), float vectors,
//! indices, and a primitive's triangle list in glTF's winding. Values are returned as read;
//! each loader reports non-finite values in its own terms.

use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

/// Accessors without a buffer view are all zeros; refuse absurd counts for them instead of
/// allocating without bound.
const MAX_ZERO_FILLED_ELEMENTS: usize = 1 << 20;

/// An accessor's bytes from its element 0 and its stride, range-checked against its buffer view
/// and buffer (no sparse accessors; a stride at least one element; every element inside the
/// view); `None` for an accessor without a buffer view (all zeros, at most 2^20 elements).
pub fn accessor_bytes<'b, B: AsRef<[u8]>>(
    buffers: &'b [B],
    acc: &gltf::Accessor<'_>,
) -> Result<Option<(&'b [u8], usize)>, String> {
    if acc.sparse().is_some() {
        return Err("sparse accessors are not supported".to_owned());
    }
    let count = acc.count();
    let elem = acc.size();
    let Some(view) = acc.view() else {
        if count > MAX_ZERO_FILLED_ELEMENTS {
            return Err(format!(
                "{count} elements without a buffer view is too many"
            ));
        }
        return Ok(None);
    };
    let buffer = buffers
        .get(view.buffer().index())
        .map(AsRef::as_ref)
        .ok_or_else(|| format!("buffer {} does not exist", view.buffer().index()))?;
    let view_end = view
        .offset()
        .checked_add(view.length())
        .filter(|&e| e <= buffer.len())
        .ok_or_else(|| {
            format!(
                "buffer view {} (offset {}, length {}) reaches past the end of buffer {} ({} \
                 bytes)",
                view.index(),
                view.offset(),
                view.length(),
                view.buffer().index(),
                buffer.len()
            )
        })?;
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(format!(
            "byteStride {stride} is smaller than an element ({elem})"
        ));
    }
    let needed = match count {
        0 => Some(acc.offset()),
        n => (n - 1)
            .checked_mul(stride)
            .and_then(|b| b.checked_add(elem))
            .and_then(|b| b.checked_add(acc.offset())),
    };
    match needed {
        Some(need) if need <= view.length() => {}
        _ => {
            return Err(format!(
                "{count} elements of {elem} bytes (stride {stride}) from offset {} reach past the \
                 end of buffer view {} ({} bytes)",
                acc.offset(),
                view.index(),
                view.length()
            ));
        }
    }
    let start = view.offset() + acc.offset();
    Ok(Some((&buffer[start..view_end], stride)))
}

/// The element at `i` of an accessor whose bytes [`accessor_bytes`] checked.
fn element(bytes: &[u8], stride: usize, i: usize) -> &[u8] {
    &bytes[i * stride..]
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// `N`-component float vectors (VEC2, VEC3 or VEC4 of FLOAT); with `allow_normalized`, also
/// normalised unsigned byte/short components (texture coordinates). An accessor without a
/// buffer view reads as zeros. Values are not finite-checked: see [`first_non_finite`].
pub fn read_floats<const N: usize, B: AsRef<[u8]>>(
    buffers: &[B],
    acc: &gltf::Accessor<'_>,
    allow_normalized: bool,
) -> Result<Vec<[f32; N]>, String> {
    let dims_ok = matches!(
        (N, acc.dimensions()),
        (2, Dimensions::Vec2) | (3, Dimensions::Vec3) | (4, Dimensions::Vec4)
    );
    let dt = acc.data_type();
    let type_ok = dt == DataType::F32
        || (allow_normalized && acc.normalized() && matches!(dt, DataType::U8 | DataType::U16));
    if !dims_ok || !type_ok {
        let expected = if allow_normalized {
            "FLOAT or normalized UNSIGNED_BYTE/UNSIGNED_SHORT"
        } else {
            "FLOAT"
        };
        return Err(format!(
            "expected VEC{N} of {expected}, found {:?} of {dt:?}{}",
            acc.dimensions(),
            if acc.normalized() {
                " (normalized)"
            } else {
                ""
            }
        ));
    }
    let Some((bytes, stride)) = accessor_bytes(buffers, acc)? else {
        return Ok(vec![[0.0; N]; acc.count()]);
    };
    Ok((0..acc.count())
        .map(|i| {
            let b = element(bytes, stride, i);
            std::array::from_fn(|c| match dt {
                DataType::U8 => f32::from(b[c]) / 255.0,
                DataType::U16 => f32::from(u16::from_le_bytes([b[2 * c], b[2 * c + 1]])) / 65535.0,
                _ => f32_at(b, 4 * c),
            })
        })
        .collect())
}

/// The first vector holding a NaN or infinite component, with its index.
pub fn first_non_finite<const N: usize>(values: &[[f32; N]]) -> Option<(usize, [f32; N])> {
    values
        .iter()
        .position(|v| !v.iter().all(|x| x.is_finite()))
        .map(|i| (i, values[i]))
}

/// Vertex indices: SCALAR of UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT. An accessor without
/// a buffer view reads as zeros. Not checked against any vertex count.
pub fn read_indices<B: AsRef<[u8]>>(
    buffers: &[B],
    acc: &gltf::Accessor<'_>,
) -> Result<Vec<u32>, String> {
    let dt = acc.data_type();
    if acc.dimensions() != Dimensions::Scalar
        || !matches!(dt, DataType::U8 | DataType::U16 | DataType::U32)
    {
        return Err(format!(
            "indices must be SCALAR of UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT, found {:?} \
             of {dt:?}",
            acc.dimensions()
        ));
    }
    let Some((bytes, stride)) = accessor_bytes(buffers, acc)? else {
        return Ok(vec![0; acc.count()]);
    };
    Ok((0..acc.count())
        .map(|i| {
            let b = element(bytes, stride, i);
            match dt {
                DataType::U8 => u32::from(b[0]),
                DataType::U16 => u32::from(u16::from_le_bytes([b[0], b[1]])),
                _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            }
        })
        .collect())
}

/// Skin joint indices (`JOINTS_n`): VEC4 of UNSIGNED_BYTE or UNSIGNED_SHORT. An accessor
/// without a buffer view reads as zeros. Not checked against any skin.
pub fn read_joints<B: AsRef<[u8]>>(
    buffers: &[B],
    acc: &gltf::Accessor<'_>,
) -> Result<Vec<[u16; 4]>, String> {
    let dt = acc.data_type();
    if acc.dimensions() != Dimensions::Vec4 || !matches!(dt, DataType::U8 | DataType::U16) {
        return Err(format!(
            "joints must be VEC4 of UNSIGNED_BYTE or UNSIGNED_SHORT, found {:?} of {dt:?}",
            acc.dimensions()
        ));
    }
    let Some((bytes, stride)) = accessor_bytes(buffers, acc)? else {
        return Ok(vec![[0; 4]; acc.count()]);
    };
    Ok((0..acc.count())
        .map(|i| {
            let b = element(bytes, stride, i);
            std::array::from_fn(|c| match dt {
                DataType::U8 => u16::from(b[c]),
                _ => u16::from_le_bytes([b[2 * c], b[2 * c + 1]]),
            })
        })
        .collect())
}

/// The POSITION accessor of a primitive drawn as triangles; `None` for point and line
/// primitives and primitives without positions (which glTF says to skip).
pub fn triangle_positions<'d>(prim: &gltf::Primitive<'d>) -> Option<gltf::Accessor<'d>> {
    let triangles = matches!(
        prim.mode(),
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    );
    triangles
        .then(|| prim.get(&gltf::Semantic::Positions))
        .flatten()
}

/// Why a primitive's triangles could not be read; each loader words it in its own error type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TriangleProblem {
    /// The indices accessor `accessor` is unreadable.
    Indices { accessor: usize, problem: String },
    /// A primitive without indices has more than 2^32 vertices.
    TooManyVertices,
    /// An index is not below the vertex count.
    IndexOutOfRange { value: u32 },
    /// The index sequence does not form triangles (see [`triangle_list`]).
    Primitive(String),
}

/// The triangles of a primitive with `vertex_count` vertices, from its indices (or `0..n`
/// without them), every index checked in range, in the winding [`triangle_list`] gives.
pub fn primitive_triangles<B: AsRef<[u8]>>(
    buffers: &[B],
    prim: &gltf::Primitive<'_>,
    vertex_count: usize,
) -> Result<Vec<[u32; 3]>, TriangleProblem> {
    let verts: Vec<u32> = match prim.indices() {
        Some(acc) => read_indices(buffers, &acc).map_err(|problem| TriangleProblem::Indices {
            accessor: acc.index(),
            problem,
        })?,
        None => {
            let n = u32::try_from(vertex_count).map_err(|_| TriangleProblem::TooManyVertices)?;
            (0..n).collect()
        }
    };
    if let Some(&value) = verts.iter().find(|&&v| v as usize >= vertex_count) {
        return Err(TriangleProblem::IndexOutOfRange { value });
    }
    triangle_list(prim.mode(), &verts).map_err(TriangleProblem::Primitive)
}

/// The triangles of a `TRIANGLES`, `TRIANGLE_STRIP` or `TRIANGLE_FAN` primitive's vertex
/// sequence, as index triples with glTF's winding (strips alternate; fans pivot on the first
/// vertex). A `TRIANGLES` sequence whose length is not a multiple of 3 is an error.
pub fn triangle_list(mode: Mode, verts: &[u32]) -> Result<Vec<[u32; 3]>, String> {
    Ok(match mode {
        Mode::Triangles => {
            if !verts.len().is_multiple_of(3) {
                return Err(format!(
                    "TRIANGLES primitive has {} indices, not a multiple of 3",
                    verts.len()
                ));
            }
            verts.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
        }
        Mode::TriangleStrip => (0..verts.len().saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [verts[i], verts[i + 1], verts[i + 2]]
                } else {
                    [verts[i], verts[i + 2], verts[i + 1]]
                }
            })
            .collect(),
        _ => (1..verts.len().saturating_sub(1))
            .map(|i| [verts[i], verts[i + 1], verts[0]])
            .collect(),
    })
}
