//! The per-step curves file format, decoded in one place: one `[axes, tokens]` F32 tensor of
//! g per episode, written by `fpl reward train` into `curves.safetensors` and by `fpl export-web`
//! into the bundle (as `curves/<id>`).

use std::collections::HashMap;

use safetensors::tensor::{Dtype, TensorView};

/// One episode's curves (axes x tokens) from its tensor; with `axes`, the tensor must hold that
/// many. The error says what is wrong with the tensor, for the caller to name the file.
pub fn decode(t: &TensorView<'_>, axes: Option<usize>) -> Result<Vec<Vec<f32>>, String> {
    if t.dtype() != Dtype::F32 {
        return Err(format!("is {:?}, expected F32", t.dtype()));
    }
    let (rows, width) = match t.shape() {
        [rows, width] => (*rows, *width),
        other => return Err(format!("has shape {other:?}, expected [axes, tokens]")),
    };
    if width == 0 || axes.is_some_and(|k| k != rows) {
        let of = axes.map_or_else(String::new, |k| format!(" for a model of {k} axes"));
        return Err(format!("has {rows} curves of {width} tokens{of}"));
    }
    if t.data().len() != rows * width * 4 {
        return Err(format!("holds {} bytes for {rows} x {width} values", t.data().len()));
    }
    let vals: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok(vals.chunks(width).map(<[f32]>::to_vec).collect())
}

/// Every episode's curves in a `curves.safetensors` file's bytes, by episode id.
pub fn decode_file(bytes: &[u8], axes: Option<usize>) -> Result<HashMap<String, Vec<Vec<f32>>>, String> {
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    st.tensors()
        .into_iter()
        .map(|(id, t)| decode(&t, axes).map(|c| (id.clone(), c)).map_err(|e| format!("{id} {e}")))
        .collect()
}

#[cfg(test)]
mod tests {
    use safetensors::tensor::{Dtype, TensorView};

    #[test]
    fn curves_decode_and_bad_tensors_are_refused() {
        let vals: Vec<u8> = [1f32, 2.0, 3.0, 4.0, 5.0, 6.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let t = TensorView::new(Dtype::F32, vec![2, 3], &vals).unwrap();
        assert_eq!(super::decode(&t, Some(2)).unwrap(), vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]);
        assert!(super::decode(&t, Some(3)).unwrap_err().contains("for a model of 3 axes"));
        let f16 = TensorView::new(Dtype::F16, vec![2, 6], &vals).unwrap();
        assert!(super::decode(&f16, None).unwrap_err().contains("expected F32"));
        let flat = TensorView::new(Dtype::F32, vec![6], &vals).unwrap();
        assert!(super::decode(&flat, None).unwrap_err().contains("expected [axes, tokens]"));
    }
}
