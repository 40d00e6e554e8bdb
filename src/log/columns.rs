//! The column conventions of the binary channels (`granlog.columns`): little-endian
//! values, byte-shuffled columns (byte p of value k at `p · n + k`), the plain columns of
//! layout 1, and a bounds-checked reader of message headers. Shared by
//! [`super::collisions`] and [`super::snapshot`].

/// Appends `n` values of `W` little-endian bytes each, byte-shuffled: byte 0 of every
/// value, then byte 1 of every value, and so on.
pub(super) fn put_planes<const W: usize>(
    out: &mut Vec<u8>,
    n: usize,
    value: impl Fn(usize) -> [u8; W],
) {
    let start = out.len();
    out.resize(start + W * n, 0);
    shuffle_into(&mut out[start..], n, 0..n, value);
}

/// Writes values `range` of a byte-shuffled column of `n` values of `W` bytes each
/// (`planes`, exactly `W · n` bytes): byte p of value k goes to `planes[p · n + k]`.
pub(super) fn shuffle_into<const W: usize>(
    planes: &mut [u8],
    n: usize,
    range: std::ops::Range<usize>,
    value: impl Fn(usize) -> [u8; W],
) {
    debug_assert_eq!(planes.len(), W * n);
    for k in range {
        for (p, b) in value(k).into_iter().enumerate() {
            planes[p * n + k] = b;
        }
    }
}

/// The `n` values of `W` bytes each in byte-shuffled `planes` (exactly `W · n` bytes).
pub(super) fn get_planes<const W: usize>(
    planes: &[u8],
    n: usize,
) -> impl Iterator<Item = [u8; W]> + '_ {
    debug_assert_eq!(planes.len(), W * n);
    (0..n).map(move |k| std::array::from_fn(|p| planes[p * n + k]))
}

/// The values of `W` bytes each stored one after the other in `col` (layout 1).
pub(super) fn plain<const W: usize>(col: &[u8]) -> impl Iterator<Item = [u8; W]> + '_ {
    col.chunks_exact(W).map(|b| b.try_into().unwrap())
}

/// Bounds-checked little-endian reader.
pub(super) struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    pub(super) fn new(data: &'a [u8]) -> Self {
        Cursor { data, at: 0 }
    }

    pub(super) fn take(&mut self, k: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(k).filter(|&e| e <= self.data.len());
        let end = end.ok_or_else(|| format!("message truncated at byte {}", self.data.len()))?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }

    pub(super) fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    pub(super) fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    pub(super) fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
}
