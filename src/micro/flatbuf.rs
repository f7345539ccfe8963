//! A bounds-checked, zero-copy FlatBuffer reader: just tables, scalars, vectors and strings.
//!
//! Every offset read from the buffer is checked before it is followed, so a hostile file
//! gives an error with the byte offset, never a panic or an out-of-bounds read. The
//! generated planus reader (src/schema/) would do the same, but it links `alloc`; this one
//! needs nothing but `core`.

/// A structural error in the FlatBuffer: what was being read and at which byte offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FbError {
    /// Byte offset in the file where the bad value sits.
    pub offset: usize,
    /// What was wrong there.
    pub what: &'static str,
}

type Result<T> = core::result::Result<T, FbError>;

fn err<T>(offset: usize, what: &'static str) -> Result<T> {
    Err(FbError { offset, what })
}

fn bytes_at(buf: &[u8], pos: usize, n: usize) -> Result<&[u8]> {
    match pos.checked_add(n) {
        Some(end) if end <= buf.len() => Ok(&buf[pos..end]),
        _ => err(pos, "read past the end of the file"),
    }
}

fn u16_at(buf: &[u8], pos: usize) -> Result<u16> {
    let b = bytes_at(buf, pos, 2)?;
    Ok(u16::from_le_bytes([b[0], b[1]]))
}

fn u32_at(buf: &[u8], pos: usize) -> Result<u32> {
    let b = bytes_at(buf, pos, 4)?;
    Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Follows the unsigned offset stored at `pos` (FlatBuffers `uoffset_t`, relative to `pos`).
fn follow(buf: &[u8], pos: usize) -> Result<usize> {
    let rel = u32_at(buf, pos)? as usize;
    match pos.checked_add(rel) {
        Some(t) if t < buf.len() => Ok(t),
        _ => err(pos, "offset points outside the file"),
    }
}

/// A table: its position and its vtable, both checked to lie inside the buffer.
#[derive(Clone, Copy, Debug)]
pub struct Table<'a> {
    buf: &'a [u8],
    pos: usize,
    vtable: usize,
    vtable_len: usize,
}

impl<'a> Table<'a> {
    /// The table's byte offset in the buffer ([`Table::at`] reads it again from there).
    pub fn position(&self) -> usize {
        self.pos
    }

    /// The length of the whole buffer the table lies in (the file).
    pub fn file_len(&self) -> usize {
        self.buf.len()
    }

    /// The root table of a finished buffer.
    pub fn root(buf: &'a [u8]) -> Result<Table<'a>> {
        let pos = follow(buf, 0)?;
        Table::at(buf, pos)
    }

    /// The table that starts at `pos`.
    pub fn at(buf: &'a [u8], pos: usize) -> Result<Table<'a>> {
        if !pos.is_multiple_of(4) {
            return err(pos, "table is not 4-byte aligned");
        }
        let soff = u32_at(buf, pos)? as i32 as i64;
        let vtable = pos as i64 - soff;
        if vtable < 0 || vtable as usize >= buf.len() || vtable % 2 != 0 {
            return err(pos, "vtable offset points outside the file");
        }
        let vtable = vtable as usize;
        let vtable_len = u16_at(buf, vtable)? as usize;
        let table_len = u16_at(buf, vtable + 2)? as usize;
        if vtable_len < 4 || !vtable_len.is_multiple_of(2) {
            return err(vtable, "vtable has a bad size");
        }
        bytes_at(buf, vtable, vtable_len)?;
        if table_len < 4 {
            return err(vtable + 2, "table has a bad size");
        }
        bytes_at(buf, pos, table_len).map_err(|_| FbError {
            offset: pos,
            what: "table runs past the end of the file",
        })?;
        Ok(Table {
            buf,
            pos,
            vtable,
            vtable_len,
        })
    }

    /// Position of field `slot`'s inline value, if the field is present.
    #[inline(always)]
    fn field(&self, slot: usize, size: usize) -> Result<Option<usize>> {
        let entry = 4 + 2 * slot;
        if entry + 2 > self.vtable_len {
            return Ok(None);
        }
        let rel = u16_at(self.buf, self.vtable + entry)? as usize;
        if rel == 0 {
            return Ok(None);
        }
        let table_len = u16_at(self.buf, self.vtable + 2)? as usize;
        if rel + size > table_len {
            return err(self.vtable + entry, "field lies outside its table");
        }
        Ok(Some(self.pos + rel))
    }

    /// An unsigned byte field (default when absent).
    pub fn u8(&self, slot: usize, default: u8) -> Result<u8> {
        Ok(match self.field(slot, 1)? {
            Some(p) => bytes_at(self.buf, p, 1)?[0],
            None => default,
        })
    }

    /// A signed byte field.
    pub fn i8(&self, slot: usize, default: i8) -> Result<i8> {
        Ok(self.u8(slot, default as u8)? as i8)
    }

    /// A bool field.
    pub fn bool(&self, slot: usize) -> Result<bool> {
        Ok(self.u8(slot, 0)? != 0)
    }

    /// A 32-bit unsigned field.
    pub fn u32(&self, slot: usize, default: u32) -> Result<u32> {
        Ok(match self.field(slot, 4)? {
            Some(p) => u32_at(self.buf, p)?,
            None => default,
        })
    }

    /// A 32-bit signed field.
    pub fn i32(&self, slot: usize, default: i32) -> Result<i32> {
        Ok(self.u32(slot, default as u32)? as i32)
    }

    /// A 64-bit unsigned field.
    pub fn u64(&self, slot: usize, default: u64) -> Result<u64> {
        Ok(match self.field(slot, 8)? {
            Some(p) => {
                let lo = u32_at(self.buf, p)? as u64;
                let hi = u32_at(self.buf, p + 4)? as u64;
                lo | (hi << 32)
            }
            None => default,
        })
    }

    /// A sub-table field.
    pub fn table(&self, slot: usize) -> Result<Option<Table<'a>>> {
        match self.field(slot, 4)? {
            Some(p) => Ok(Some(Table::at(self.buf, follow(self.buf, p)?)?)),
            None => Ok(None),
        }
    }

    /// A vector field whose elements are `elem_size` bytes each (scalars, or 4-byte offsets).
    pub fn vector(&self, slot: usize, elem_size: usize) -> Result<Option<Vector<'a>>> {
        match self.field(slot, 4)? {
            Some(p) => Ok(Some(Vector::at(self.buf, follow(self.buf, p)?, elem_size)?)),
            None => Ok(None),
        }
    }

    /// A string field, checked to be UTF-8.
    #[inline(always)]
    pub fn str(&self, slot: usize) -> Result<Option<&'a str>> {
        match self.vector(slot, 1)? {
            Some(v) => match core::str::from_utf8(v.bytes()) {
                Ok(s) => Ok(Some(s)),
                Err(_) => err(v.start, "string is not UTF-8"),
            },
            None => Ok(None),
        }
    }
}

/// A vector: length-prefixed elements, the whole range checked to lie inside the buffer.
#[derive(Clone, Copy, Debug)]
pub struct Vector<'a> {
    buf: &'a [u8],
    start: usize,
    len: usize,
    elem_size: usize,
}

impl<'a> Vector<'a> {
    fn at(buf: &'a [u8], pos: usize, elem_size: usize) -> Result<Vector<'a>> {
        if !pos.is_multiple_of(4) {
            return err(pos, "vector is not 4-byte aligned");
        }
        let len = u32_at(buf, pos)? as usize;
        let start = pos + 4;
        match len.checked_mul(elem_size) {
            Some(n) => {
                bytes_at(buf, start, n).map_err(|_| FbError {
                    offset: pos,
                    what: "vector runs past the end of the file",
                })?;
            }
            None => return err(pos, "vector length overflows"),
        }
        Ok(Vector {
            buf,
            start,
            len,
            elem_size,
        })
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Byte offset of the first element in the file.
    pub fn start(&self) -> usize {
        self.start
    }

    /// The raw element bytes.
    pub fn bytes(&self) -> &'a [u8] {
        &self.buf[self.start..self.start + self.len * self.elem_size]
    }

    /// Element `i` as a 32-bit signed integer (`[int]`, `[uint]` vectors).
    pub fn i32(&self, i: usize) -> Result<i32> {
        self.check(i, 4)?;
        Ok(u32_at(self.buf, self.start + 4 * i)? as i32)
    }

    /// Element `i` as a 32-bit float.
    pub fn f32(&self, i: usize) -> Result<f32> {
        self.check(i, 4)?;
        Ok(f32::from_bits(u32_at(self.buf, self.start + 4 * i)?))
    }

    /// Element `i` as a 64-bit signed integer.
    pub fn i64(&self, i: usize) -> Result<i64> {
        self.check(i, 8)?;
        let p = self.start + 8 * i;
        let lo = u32_at(self.buf, p)? as u64;
        let hi = u32_at(self.buf, p + 4)? as u64;
        Ok((lo | (hi << 32)) as i64)
    }

    /// Element `i` of a vector of tables.
    pub fn table(&self, i: usize) -> Result<Table<'a>> {
        self.check(i, 4)?;
        let p = self.start + 4 * i;
        Table::at(self.buf, follow(self.buf, p)?)
    }

    fn check(&self, i: usize, size: usize) -> Result<()> {
        if i >= self.len || self.elem_size != size {
            return err(self.start, "vector element out of range");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-assembled buffer: root table with a u32 field (slot 0 = 7) and an [int]
    /// vector (slot 1 = [5, -2]).
    fn sample() -> [u8; 40] {
        let mut b = [0u8; 40];
        // root offset -> table at 16
        b[0..4].copy_from_slice(&16u32.to_le_bytes());
        // vtable at 8: len 8, table len 12, slot0 at +4, slot1 at +8
        b[8..10].copy_from_slice(&8u16.to_le_bytes());
        b[10..12].copy_from_slice(&12u16.to_le_bytes());
        b[12..14].copy_from_slice(&4u16.to_le_bytes());
        b[14..16].copy_from_slice(&8u16.to_le_bytes());
        // table at 16: soffset = 16 - 8 = 8
        b[16..20].copy_from_slice(&8i32.to_le_bytes());
        b[20..24].copy_from_slice(&7u32.to_le_bytes());
        // vector offset at 24 -> 28
        b[24..28].copy_from_slice(&4u32.to_le_bytes());
        b[28..32].copy_from_slice(&2u32.to_le_bytes());
        b[32..36].copy_from_slice(&5i32.to_le_bytes());
        b[36..40].copy_from_slice(&(-2i32).to_le_bytes());
        b
    }

    #[test]
    fn reads_fields_and_defaults() {
        let b = sample();
        let t = Table::root(&b).unwrap();
        assert_eq!(t.u32(0, 0).unwrap(), 7);
        assert_eq!(t.u32(5, 99).unwrap(), 99, "absent slot gives the default");
        let v = t.vector(1, 4).unwrap().unwrap();
        assert_eq!((v.len(), v.i32(0).unwrap(), v.i32(1).unwrap()), (2, 5, -2));
        assert!(v.i32(2).is_err());
    }

    #[test]
    fn rejects_vector_running_off_the_end() {
        let mut b = sample();
        b[28..32].copy_from_slice(&3u32.to_le_bytes());
        let t = Table::root(&b).unwrap();
        assert_eq!(t.vector(1, 4).unwrap_err().offset, 28);
    }

    #[test]
    fn rejects_bad_vtable() {
        let mut b = sample();
        b[16..20].copy_from_slice(&1000i32.to_le_bytes());
        assert!(Table::root(&b).is_err());
        let mut b = sample();
        b[0..4].copy_from_slice(&1000u32.to_le_bytes());
        assert!(Table::root(&b).is_err());
    }
}
