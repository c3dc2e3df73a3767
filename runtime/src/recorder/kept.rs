//! The last plan an agent sent, kept where a restart finds it at once, without a
//! system call per turn: `<out>/<name>.sent`, a file mapped shared into memory. A
//! store into the mapping is in the kernel's page cache the moment it is made, so it
//! survives a SIGKILL of the process (not a crash of the host, which the run does not
//! survive either). The recorder's own frames reach the disk within its flush period.
//!
//! Layout: two slots of equal size, each `[seq u64][len u64][fnv u64][len bytes]`
//! (little-endian; the bytes are the bincode of a [`PlanMsg`]). A plan goes into the
//! slot the older one is in: bytes, then length and checksum, then the sequence
//! number, so a process killed mid-store leaves the other slot intact, and the reader
//! takes the valid slot with the larger sequence number.

use super::PlanMsg;
use mpc::team_kind::StateDigest;
use std::path::{Path, PathBuf};
use std::sync::atomic::{fence, Ordering};

const HEADER: usize = 24;
/// The smallest slot (a page: a masses plan of horizon 10 is about 700 bytes).
const MIN_SLOT: usize = 4096;

/// `<out>/<name>.sent`, beside the recording `<out>/<name>.rec`.
pub fn kept_path(recording: &Path) -> PathBuf {
    recording.with_extension("sent")
}

/// A shared mapping of the two-slot file.
pub struct Kept {
    path: PathBuf,
    map: *mut u8,
    slot: usize,
    seq: u64,
    buf: Vec<u8>,
}

// the mapping is owned by this value alone
unsafe impl Send for Kept {}

impl Kept {
    /// The file for `recording`, made anew with `first` in it (its predecessor's,
    /// if any, stays until then; a restarted process continues its sequence, so its
    /// first plan is the newer).
    pub fn create(recording: &Path, first: &PlanMsg) -> Result<Self, String> {
        let path = kept_path(recording);
        let seq = read_slots(&path).map_or(0, |(seq, _)| seq);
        let mut k = Self {
            path,
            map: std::ptr::null_mut(),
            slot: 0,
            seq,
            buf: Vec::new(),
        };
        k.keep(first)?;
        Ok(k)
    }

    /// Stores `m` as the newest kept plan.
    pub fn keep(&mut self, m: &PlanMsg) -> Result<(), String> {
        self.buf.clear();
        bincode::serde::encode_into_std_write(m, &mut self.buf, bincode::config::standard())
            .map_err(|e| format!("{}: {e}", self.path.display()))?;
        if HEADER + self.buf.len() <= self.slot {
            self.store();
            return Ok(());
        }
        // a larger file, written whole and renamed over the old one (rare: a slot holds
        // a page, or twice the largest plan seen)
        let slot = (2 * (HEADER + self.buf.len())).next_multiple_of(MIN_SLOT);
        let tmp = self.map_file(slot)?;
        self.store();
        std::fs::rename(&tmp, &self.path)
            .map_err(|e| format!("{}: cannot rename: {e}", self.path.display()))
    }

    /// Writes the encoded plan in `buf` into the slot of the older one.
    fn store(&mut self) {
        self.seq += 1;
        let base = (self.seq % 2) as usize * self.slot;
        // SAFETY: the mapping is 2 × slot bytes long and HEADER + len ≤ slot
        unsafe {
            let at = self.map.add(base);
            std::ptr::copy_nonoverlapping(self.buf.as_ptr(), at.add(HEADER), self.buf.len());
            write_u64(at.add(8), self.buf.len() as u64);
            write_u64(at.add(16), checksum(&self.buf));
            fence(Ordering::Release);
            write_u64(at, self.seq);
        }
    }

    /// Maps a new file of two `slot`-byte slots, `<name>.sent.tmp` (the caller renames
    /// it into place once it holds a plan).
    fn map_file(&mut self, slot: usize) -> Result<PathBuf, String> {
        let shown = self.path.display().to_string();
        let err = |what: &str, e: std::io::Error| format!("{shown}: {what}: {e}");
        let tmp = self.path.with_extension("sent.tmp");
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .map_err(|e| err("cannot create", e))?;
        file.set_len(2 * slot as u64)
            .map_err(|e| err("cannot size", e))?;
        // SAFETY: a fresh shared mapping of the whole file, checked below
        let map = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                2 * slot,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                std::os::fd::AsRawFd::as_raw_fd(&file),
                0,
            )
        };
        if map == libc::MAP_FAILED {
            return Err(err("cannot map", std::io::Error::last_os_error()));
        }
        self.unmap();
        self.map = map.cast();
        self.slot = slot;
        Ok(tmp)
    }

    fn unmap(&mut self) {
        if !self.map.is_null() {
            // SAFETY: the mapping made in `map_file`, of this length
            unsafe { libc::munmap(self.map.cast(), 2 * self.slot) };
            self.map = std::ptr::null_mut();
        }
    }
}

impl Drop for Kept {
    fn drop(&mut self) {
        self.unmap();
    }
}

/// The newest plan kept for `recording` (`None`: no file, or no valid slot).
pub fn read_kept(recording: &Path) -> Option<PlanMsg> {
    let (_, bytes) = read_slots(&kept_path(recording))?;
    bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
        .ok()
        .map(|(m, _)| m)
}

/// The valid slot with the larger sequence number: `(seq, bytes)`.
fn read_slots(path: &Path) -> Option<(u64, Vec<u8>)> {
    let file = std::fs::read(path).ok()?;
    let slot = file.len() / 2;
    (0..2)
        .filter_map(|i| {
            let s = file.get(i * slot..(i + 1) * slot)?;
            let word = |at: usize| u64::from_le_bytes(s[at..at + 8].try_into().expect("8 bytes"));
            if s.len() < HEADER {
                return None;
            }
            let (seq, len) = (word(0), word(8) as usize);
            let bytes = s.get(HEADER..HEADER.checked_add(len)?)?;
            (seq > 0 && checksum(bytes) == word(16)).then(|| (seq, bytes.to_vec()))
        })
        .max_by_key(|(seq, _)| *seq)
}

/// # Safety
/// `at` is valid for 8 bytes of writes.
unsafe fn write_u64(at: *mut u8, v: u64) {
    std::ptr::copy_nonoverlapping(v.to_le_bytes().as_ptr(), at, 8);
}

/// FNV-1a of the bytes ([`StateDigest`]'s hash).
fn checksum(bytes: &[u8]) -> u64 {
    let mut d = StateDigest::default();
    d.add_bytes(bytes);
    d.value()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(step: u64, n: usize) -> PlanMsg {
        PlanMsg {
            step,
            subsystem: 1,
            source: 1,
            status: 0,
            nx: 2,
            nu: 1,
            nstates: 0,
            ninputs: 0,
            nrows: 0,
            nshared: 0,
            arrival: 0,
            cost: 0.5,
            payload: (0..n).map(|i| i as f64).collect(),
        }
    }

    #[test]
    fn the_newest_plan_survives_a_torn_store_and_a_restart() {
        let dir = std::env::temp_dir().join(format!("dmpc-kept-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rec = dir.join("agent-1.rec");
        assert_eq!(read_kept(&rec), None);
        let mut k = Kept::create(&rec, &plan(0, 20)).unwrap();
        for s in 1..5 {
            k.keep(&plan(s, 20)).unwrap();
        }
        assert_eq!(read_kept(&rec), Some(plan(4, 20)));
        // a plan larger than a slot: the file grows, the plan is kept
        k.keep(&plan(5, 2000)).unwrap();
        assert_eq!(read_kept(&rec), Some(plan(5, 2000)));
        k.keep(&plan(6, 3)).unwrap();
        assert_eq!(read_kept(&rec), Some(plan(6, 3)));
        // a store torn before its sequence number: the other slot's plan is read
        let mut bytes = std::fs::read(kept_path(&rec)).unwrap();
        let slot = bytes.len() / 2;
        let newest = (0..2)
            .max_by_key(|i| u64::from_le_bytes(bytes[i * slot..i * slot + 8].try_into().unwrap()))
            .unwrap();
        bytes[newest * slot + HEADER] ^= 0xff;
        std::fs::write(kept_path(&rec), &bytes).unwrap();
        assert_eq!(read_kept(&rec), Some(plan(5, 2000)));
        // a restarted process continues the sequence: its first plan is the newest
        drop(k);
        let _again = Kept::create(&rec, &plan(9, 20)).unwrap();
        assert_eq!(read_kept(&rec), Some(plan(9, 20)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
