//! The state's arrays: each a [`Column`], whose elements are a heap block of their own (as a
//! `Vec`'s) or a slot of a [`Region`] shared with the state's other columns.
//!
//! Why a region: with each array a heap block of its own, glibc maps every large one at the
//! same offset within a page, and a step that walks a dozen per-body streams was 3–7 % slower
//! than with the same arrays side by side in one block (measured on two builds, at any padding
//! between them). [`Packer`] lays a state's columns out one after another in one region; a
//! column that must grow past its slot leaves the region for a block of its own again.
use std::alloc::{alloc, dealloc, Layout};
use std::fmt;
use std::mem::{size_of, ManuallyDrop};
use std::ops::{Deref, DerefMut};
use std::ptr::NonNull;
use std::sync::Arc;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Slots start on cache lines.
const SLOT_ALIGN: usize = 64;

/// One block of memory holding the slots of several columns; freed when the last leaves.
pub(crate) struct Region {
    ptr: NonNull<u8>,
    layout: Layout,
}

// The region is only raw memory; each column owns its slot's elements.
unsafe impl Send for Region {}
unsafe impl Sync for Region {}

impl Region {
    fn new(bytes: usize) -> Arc<Region> {
        let layout = Layout::from_size_align(bytes.max(SLOT_ALIGN), page_size()).expect("a region's size overflows");
        let ptr = NonNull::new(unsafe { alloc(layout) }).unwrap_or_else(|| std::alloc::handle_alloc_error(layout));
        Arc::new(Region { ptr, layout })
    }

    /// Hands the whole pages of `bytes` at `start` back to the system: a column that left the
    /// region no longer needs them, and the region lives on for the others.
    fn release(&self, start: *const u8, bytes: usize) {
        let page = page_size();
        let (from, to) = ((start as usize).next_multiple_of(page), (start as usize + bytes) / page * page);
        if to > from {
            advise_unused(from as *mut u8, to - from);
        }
    }
}

impl Drop for Region {
    fn drop(&mut self) {
        unsafe { dealloc(self.ptr.as_ptr(), self.layout) }
    }
}

#[cfg(unix)]
fn page_size() -> usize {
    unsafe { libc::sysconf(libc::_SC_PAGESIZE) as usize }
}
#[cfg(not(unix))]
fn page_size() -> usize {
    4096
}

#[cfg(unix)]
fn advise_unused(start: *mut u8, bytes: usize) {
    // Advice only: if refused, the pages stay until the region is freed.
    unsafe { libc::madvise(start as *mut libc::c_void, bytes, libc::MADV_DONTNEED) };
}
#[cfg(not(unix))]
fn advise_unused(_start: *mut u8, _bytes: usize) {}

/// An array of plain values (`Copy`: nothing to drop), used as a slice.
pub struct Column<T: Copy> {
    ptr: NonNull<T>,
    len: usize,
    cap: usize,
    /// The region holding the slot; `None` when the elements are a block of their own, with
    /// `ptr` and `cap` those of the `Vec` it was made from.
    region: Option<Arc<Region>>,
}

unsafe impl<T: Copy + Send> Send for Column<T> {}
unsafe impl<T: Copy + Sync> Sync for Column<T> {}

impl<T: Copy> Column<T> {
    /// Whether the elements sit in a region's slot.
    #[cfg(test)]
    fn in_region(&self) -> bool {
        self.region.is_some()
    }

    /// Makes room for `additional` more elements. A column in a region whose slot cannot take
    /// them leaves it for a block of its own, of twice its length at least (as a `Vec` grows),
    /// and gives the slot's pages back.
    pub fn reserve(&mut self, additional: usize) {
        if self.len + additional <= self.cap {
            return;
        }
        // The column is left whole if an allocation below fails: its block or slot is let go
        // only once the new one holds the elements.
        let v = if self.region.is_some() {
            let mut v = Vec::with_capacity((self.len + additional).max(2 * self.len));
            v.extend_from_slice(self);
            self.let_go();
            v
        } else {
            let mut v = ManuallyDrop::new(unsafe { Vec::from_raw_parts(self.ptr.as_ptr(), self.len, self.cap) });
            v.reserve(additional);
            ManuallyDrop::into_inner(v)
        };
        self.set_own(v);
    }

    pub fn push(&mut self, x: T) {
        self.reserve(1);
        unsafe { self.ptr.as_ptr().add(self.len).write(x) };
        self.len += 1;
    }

    pub fn extend_from_slice(&mut self, xs: &[T]) {
        self.reserve(xs.len());
        unsafe { std::ptr::copy_nonoverlapping(xs.as_ptr(), self.ptr.as_ptr().add(self.len), xs.len()) };
        self.len += xs.len();
    }

    pub fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    fn set_own(&mut self, v: Vec<T>) {
        let mut v = ManuallyDrop::new(v);
        self.ptr = NonNull::new(v.as_mut_ptr()).expect("a Vec's pointer is never null");
        self.len = v.len();
        self.cap = v.capacity();
    }

    /// Lets go of where the elements are, once copied elsewhere: frees a block of their own,
    /// or gives a slot's pages back and leaves its region.
    fn let_go(&mut self) {
        match self.region.take() {
            Some(region) => region.release(self.ptr.as_ptr() as *const u8, self.cap * size_of::<T>()),
            None => drop(unsafe { Vec::from_raw_parts(self.ptr.as_ptr(), 0, self.cap) }),
        }
    }
}

impl<T: Copy> Drop for Column<T> {
    /// A block of its own is freed; a slot goes with its region, once its last column has.
    fn drop(&mut self) {
        if self.region.is_none() {
            self.let_go();
        }
    }
}

/// What is done to each column of a state in turn, with the room its slot should have (a
/// closure generic over the element type, which Rust has no other way to write).
pub(crate) trait EachColumn {
    fn column<T: Copy>(&mut self, c: &mut Column<T>, cap: usize);
}

/// Whether the columns visited all lie in one region.
#[derive(Default)]
pub(crate) struct SharedRegion {
    first: Option<*const Region>,
    apart: bool,
}

impl SharedRegion {
    pub(crate) fn all(&self) -> bool {
        !self.apart
    }
}

impl EachColumn for SharedRegion {
    fn column<T: Copy>(&mut self, c: &mut Column<T>, _cap: usize) {
        match &c.region {
            Some(r) => self.apart |= *self.first.get_or_insert(Arc::as_ptr(r)) != Arc::as_ptr(r),
            None => self.apart = true,
        }
    }
}

/// The bytes of a region for the columns visited.
#[derive(Default)]
pub(crate) struct Measure(usize);

impl Measure {
    pub(crate) fn bytes(&self) -> usize {
        self.0
    }
}

impl EachColumn for Measure {
    fn column<T: Copy>(&mut self, c: &mut Column<T>, cap: usize) {
        self.0 += slot(c, cap).1;
    }
}

/// Moves the columns visited into one new region of the size [`Measure`] gave for them, one
/// after another, each freeing where it was (its own block, or its old slot's pages) once
/// copied.
pub(crate) struct Packer {
    region: Arc<Region>,
    next: usize,
}

impl Packer {
    pub(crate) fn new(bytes: usize) -> Self {
        Packer { region: Region::new(bytes), next: 0 }
    }
}

impl EachColumn for Packer {
    fn column<T: Copy>(&mut self, c: &mut Column<T>, cap: usize) {
        let (cap, bytes) = slot(c, cap);
        assert!(self.next + bytes <= self.region.layout.size(), "a column placed was not measured");
        let slot = unsafe { self.region.ptr.as_ptr().add(self.next) } as *mut T;
        unsafe { std::ptr::copy_nonoverlapping(c.ptr.as_ptr(), slot, c.len) };
        self.next += bytes;
        c.let_go();
        c.ptr = NonNull::new(slot).expect("a slot's pointer is never null");
        c.cap = cap;
        c.region = Some(Arc::clone(&self.region));
    }
}

/// The room of `c`'s slot (`cap`, or its length if more) and the slot's bytes.
fn slot<T: Copy>(c: &Column<T>, cap: usize) -> (usize, usize) {
    let cap = cap.max(c.len);
    (cap, slot_bytes::<T>(cap))
}

fn slot_bytes<T>(cap: usize) -> usize {
    (cap * size_of::<T>()).next_multiple_of(SLOT_ALIGN)
}

impl<T: Copy> Deref for Column<T> {
    type Target = [T];
    #[inline(always)]
    fn deref(&self) -> &[T] {
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr(), self.len) }
    }
}

impl<T: Copy> DerefMut for Column<T> {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut [T] {
        unsafe { std::slice::from_raw_parts_mut(self.ptr.as_ptr(), self.len) }
    }
}

impl<T: Copy> From<Vec<T>> for Column<T> {
    fn from(v: Vec<T>) -> Self {
        let mut c = Column { ptr: NonNull::dangling(), len: 0, cap: 0, region: None };
        c.set_own(v);
        c
    }
}

impl<T: Copy> Default for Column<T> {
    fn default() -> Self {
        Vec::new().into()
    }
}

/// A clone is a block of its own.
impl<T: Copy> Clone for Column<T> {
    fn clone(&self) -> Self {
        self.to_vec().into()
    }
}

impl<'a, T: Copy> IntoIterator for &'a Column<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<T: Copy + PartialEq> PartialEq for Column<T> {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl<T: Copy + PartialEq> PartialEq<Vec<T>> for Column<T> {
    fn eq(&self, other: &Vec<T>) -> bool {
        self[..] == other[..]
    }
}

impl<T: Copy + fmt::Debug> fmt::Debug for Column<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self[..].fmt(f)
    }
}

/// Written and read as a sequence, as a `Vec` is: checkpoints do not change.
impl<T: Copy + Serialize> Serialize for Column<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl<'de, T: Copy + Deserialize<'de>> Deserialize<'de> for Column<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Vec::<T>::deserialize(d).map(Column::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column(values: std::ops::Range<u64>) -> Column<u64> {
        values.collect::<Vec<_>>().into()
    }

    fn visit(cols: &mut [&mut Column<u64>], room: usize, f: &mut impl EachColumn) {
        for c in cols.iter_mut() {
            let cap = c.len() + room;
            f.column(c, cap);
        }
    }

    fn packed(cols: &mut [&mut Column<u64>], room: usize) {
        let mut m = Measure::default();
        visit(cols, room, &mut m);
        visit(cols, room, &mut Packer::new(m.bytes()));
    }

    fn share(cols: &mut [&mut Column<u64>]) -> bool {
        let mut s = SharedRegion::default();
        visit(cols, 0, &mut s);
        s.all()
    }

    #[test]
    fn placed_columns_keep_their_elements_side_by_side() {
        let (mut a, mut b) = (column(0..1000), column(5000..5003));
        packed(&mut [&mut a, &mut b], 0);
        assert!(a.in_region() && b.in_region());
        assert_eq!(a.to_vec(), (0..1000).collect::<Vec<_>>());
        assert_eq!(b.to_vec(), [5000, 5001, 5002]);
        // one after another, each slot on a cache line
        assert_eq!(b.as_ptr() as usize - a.as_ptr() as usize, slot_bytes::<u64>(1000));
        assert_eq!(a.as_ptr() as usize % SLOT_ALIGN, 0);
        assert!(share(&mut [&mut a, &mut b]));
    }

    #[test]
    fn a_column_grows_in_its_slot_then_leaves_the_region_and_the_others_stay() {
        let (mut a, mut b) = (column(0..10), column(20..30));
        packed(&mut [&mut a, &mut b], 2);
        let slot = a.as_ptr();
        a.push(10);
        a.extend_from_slice(&[11]);
        assert!(a.in_region() && a.as_ptr() == slot, "room in the slot is used in place");
        a.push(12);
        assert!(!a.in_region(), "past its slot a column is a block of its own");
        assert_eq!(a.to_vec(), (0..13).collect::<Vec<_>>());
        assert!(a.cap >= 20);
        assert!(b.in_region());
        assert_eq!(b.to_vec(), (20..30).collect::<Vec<_>>());
        b.truncate(3);
        b.extend_from_slice(&[7, 7]);
        assert_eq!(b.to_vec(), [20, 21, 22, 7, 7]);
        drop(b); // the region goes with its last column
        a.clear();
        assert!(a.is_empty());
    }

    #[test]
    fn a_column_placed_again_leaves_its_old_region() {
        let (mut a, mut b) = (column(0..100_000), column(0..3));
        packed(&mut [&mut a, &mut b], 0);
        b.push(3); // b leaves; a alone holds the first region
        assert!(!share(&mut [&mut a, &mut b]));
        packed(&mut [&mut a, &mut b], 0);
        assert!(share(&mut [&mut a, &mut b]));
        assert_eq!(a.iter().sum::<u64>(), 99_999 * 100_000 / 2);
        assert_eq!(b.to_vec(), [0, 1, 2, 3]);
    }

    #[test]
    fn written_and_read_as_a_vec_is() {
        let c: Column<u32> = vec![1, 2, 3].into();
        let (mut as_column, mut as_vec) = (Vec::new(), Vec::new());
        ciborium::into_writer(&c, &mut as_column).unwrap();
        ciborium::into_writer(&vec![1u32, 2, 3], &mut as_vec).unwrap();
        assert_eq!(as_column, as_vec);
        let back: Column<u32> = ciborium::from_reader(&as_vec[..]).unwrap();
        assert_eq!(back, c);
    }
}
