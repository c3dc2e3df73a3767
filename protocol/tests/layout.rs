//! The memory layout of every `#[repr(C)]` message: processes that share a service map
//! the same bytes, so size, alignment and field offsets are part of the wire. The
//! expected values are computed by hand from the repr(C) rules (fields in declaration
//! order, each at the next multiple of its alignment; the struct's alignment is its
//! largest field's; its size is rounded up to that alignment). All fields are `u32`
//! (size 4, align 4), `u64` or `f64` (size 8, align 8 on the 64-bit targets the runtime
//! runs on; [`primitives`] checks that assumption first).
//!
//! Also: each message survives a copy of its bytes to an unaligned buffer and back, its
//! derived `ZeroCopySend` type name, and the trait bounds `ports` puts on it.

use dmpc_protocol::{
    CommandHeader, CommitHeader, ControlMsg, HelloMsg, MeasurementHeader, PlanHeader, TokenHeader,
    Zeroable,
};
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;
use std::mem::{align_of, offset_of, size_of, MaybeUninit};

/// The field sizes and alignments the hand computations below assume.
#[test]
fn primitives() {
    assert_eq!((size_of::<u32>(), align_of::<u32>()), (4, 4));
    assert_eq!((size_of::<u64>(), align_of::<u64>()), (8, 8));
    assert_eq!((size_of::<f64>(), align_of::<f64>()), (8, 8));
}

/// Copies the bytes of `v` (padding included, as `MaybeUninit<u8>`: padding bytes are
/// uninitialized and never read as `u8`, so they are not compared) to an odd address of
/// a byte buffer, then reads a `T` back from there with an unaligned read.
fn through_bytes<T: Copy>(v: &T) -> T {
    const CAP: usize = 256;
    let n = size_of::<T>();
    assert!(n < CAP, "buffer too small for {n} bytes");
    let mut buf = [MaybeUninit::<u8>::uninit(); CAP];
    // SAFETY: `v` is valid for `n` bytes; `buf[1..1 + n]` is in bounds and does not
    // overlap `v`; the bytes copied are a whole `T` (initialized fields, uninitialized
    // padding), which `read_unaligned` may read at any address.
    unsafe {
        let dst = buf.as_mut_ptr().add(1);
        std::ptr::copy_nonoverlapping((v as *const T).cast::<MaybeUninit<u8>>(), dst, n);
        std::ptr::read_unaligned(dst.cast::<T>())
    }
}

/// The type name the `ZeroCopySend` derive gives `T` (`#[type_name(..)]`): iceoryx2
/// compares it when a process opens a service another created.
fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: only reads the name; the layout it stands for is what this file checks.
    unsafe { <T as ZeroCopySend>::type_name() }
}

// The bounds `ports` puts on what it sends: a slice service's header
// (`send_slice`, `slice_publisher`), a fixed-size message (`send`, `publisher`) and a
// slice element (`send_slice`).
fn slice_header<H: Debug + ZeroCopySend + Default + Copy>() {}
fn fixed_message<T: Debug + ZeroCopySend + Zeroable>() {}
fn slice_element<T: Debug + ZeroCopySend + Copy + Default>() {}

#[test]
fn bounds_of_ports() {
    // the headers and slices `Ports::create_all` opens the services with
    slice_header::<PlanHeader>();
    slice_header::<MeasurementHeader>();
    slice_header::<TokenHeader>();
    slice_header::<CommandHeader>();
    slice_header::<CommitHeader>();
    fixed_message::<HelloMsg>();
    fixed_message::<ControlMsg>();
    slice_element::<f64>();
    slice_element::<u64>();
    slice_element::<u32>();
}

#[test]
fn type_names() {
    assert_eq!(type_name::<PlanHeader>(), "dmpc::PlanHeader");
    assert_eq!(type_name::<TokenHeader>(), "dmpc::TokenHeader");
    assert_eq!(type_name::<MeasurementHeader>(), "dmpc::MeasurementHeader");
    assert_eq!(type_name::<CommandHeader>(), "dmpc::CommandHeader");
    assert_eq!(type_name::<CommitHeader>(), "dmpc::CommitHeader");
    assert_eq!(type_name::<HelloMsg>(), "dmpc::Hello");
    assert_eq!(type_name::<ControlMsg>(), "dmpc::Control");
}

// ---------------------------------------------------------------------------------
// PlanHeader
//   step           u64   0..8
//   subsystem      u32   8..12
//   source         u32  12..16
//   status         u32  16..20
//   nx             u32  20..24
//   nu             u32  24..28
//   nstates        u32  28..32
//   ninputs        u32  32..36
//   nrows          u32  36..40
//   nshared        u32  40..44
//   arrival        u32  44..48
//   host           u32  48..52
//   (padding           52..56, to align the next u64 to 8)
//   token_sent_ns  u64  56..64
//   woke_ns        u64  64..72
//   published_ns   u64  72..80
//   solve_ns       u64  80..88
//   cost           f64  88..96
//   size 96 (a multiple of 8, no trailing padding), align 8

#[test]
fn plan_header_layout() {
    assert_eq!(size_of::<PlanHeader>(), 96);
    assert_eq!(align_of::<PlanHeader>(), 8);
    assert_eq!(offset_of!(PlanHeader, step), 0);
    assert_eq!(offset_of!(PlanHeader, subsystem), 8);
    assert_eq!(offset_of!(PlanHeader, source), 12);
    assert_eq!(offset_of!(PlanHeader, status), 16);
    assert_eq!(offset_of!(PlanHeader, nx), 20);
    assert_eq!(offset_of!(PlanHeader, nu), 24);
    assert_eq!(offset_of!(PlanHeader, nstates), 28);
    assert_eq!(offset_of!(PlanHeader, ninputs), 32);
    assert_eq!(offset_of!(PlanHeader, nrows), 36);
    assert_eq!(offset_of!(PlanHeader, nshared), 40);
    assert_eq!(offset_of!(PlanHeader, arrival), 44);
    assert_eq!(offset_of!(PlanHeader, host), 48);
    assert_eq!(offset_of!(PlanHeader, token_sent_ns), 56);
    assert_eq!(offset_of!(PlanHeader, woke_ns), 64);
    assert_eq!(offset_of!(PlanHeader, published_ns), 72);
    assert_eq!(offset_of!(PlanHeader, solve_ns), 80);
    assert_eq!(offset_of!(PlanHeader, cost), 88);
}

#[test]
fn plan_header_round_trip() {
    let a = PlanHeader {
        step: 0x0102_0304_0506_0708,
        subsystem: 11,
        source: 12,
        status: 13,
        nx: 14,
        nu: 15,
        nstates: 16,
        ninputs: 17,
        nrows: 18,
        nshared: 19,
        arrival: 20,
        host: 21,
        token_sent_ns: 0x1112_1314_1516_1718,
        woke_ns: 0x2122_2324_2526_2728,
        published_ns: 0x3132_3334_3536_3738,
        solve_ns: 0x4142_4344_4546_4748,
        cost: -1234.5678,
    };
    let b = through_bytes(&a);
    assert_eq!(b.step, a.step);
    assert_eq!(b.subsystem, a.subsystem);
    assert_eq!(b.source, a.source);
    assert_eq!(b.status, a.status);
    assert_eq!(b.nx, a.nx);
    assert_eq!(b.nu, a.nu);
    assert_eq!(b.nstates, a.nstates);
    assert_eq!(b.ninputs, a.ninputs);
    assert_eq!(b.nrows, a.nrows);
    assert_eq!(b.nshared, a.nshared);
    assert_eq!(b.arrival, a.arrival);
    assert_eq!(b.host, a.host);
    assert_eq!(b.token_sent_ns, a.token_sent_ns);
    assert_eq!(b.woke_ns, a.woke_ns);
    assert_eq!(b.published_ns, a.published_ns);
    assert_eq!(b.solve_ns, a.solve_ns);
    assert_eq!(b.cost.to_bits(), a.cost.to_bits());
}

// ---------------------------------------------------------------------------------
// TokenHeader
//   step        u64   0..8
//   sent_ns     u64   8..16
//   holder      u32  16..20
//   position    u32  20..24
//   agents      u32  24..28
//   subsystems  u32  28..32
//   host        u32  32..36
//   (trailing padding 36..40, to a multiple of the alignment 8)
//   size 40, align 8

#[test]
fn token_header_layout() {
    assert_eq!(size_of::<TokenHeader>(), 40);
    assert_eq!(align_of::<TokenHeader>(), 8);
    assert_eq!(offset_of!(TokenHeader, step), 0);
    assert_eq!(offset_of!(TokenHeader, sent_ns), 8);
    assert_eq!(offset_of!(TokenHeader, holder), 16);
    assert_eq!(offset_of!(TokenHeader, position), 20);
    assert_eq!(offset_of!(TokenHeader, agents), 24);
    assert_eq!(offset_of!(TokenHeader, subsystems), 28);
    assert_eq!(offset_of!(TokenHeader, host), 32);
}

#[test]
fn token_header_round_trip() {
    let a = TokenHeader {
        step: 0x0102_0304_0506_0708,
        sent_ns: 0x1112_1314_1516_1718,
        holder: 31,
        position: 32,
        agents: 33,
        subsystems: 34,
        host: 35,
    };
    let b = through_bytes(&a);
    assert_eq!(b.step, a.step);
    assert_eq!(b.sent_ns, a.sent_ns);
    assert_eq!(b.holder, a.holder);
    assert_eq!(b.position, a.position);
    assert_eq!(b.agents, a.agents);
    assert_eq!(b.subsystems, a.subsystems);
    assert_eq!(b.host, a.host);
}

// ---------------------------------------------------------------------------------
// MeasurementHeader
//   step         u64   0..8
//   measured_ns  u64   8..16
//   subsystem    u32  16..20
//   nx           u32  20..24
//   nu           u32  24..28
//   irregular    u32  28..32
//   coordinated  u32  32..36
//   host         u32  36..40
//   size 40 (a multiple of 8, no padding), align 8

#[test]
fn measurement_header_layout() {
    assert_eq!(size_of::<MeasurementHeader>(), 40);
    assert_eq!(align_of::<MeasurementHeader>(), 8);
    assert_eq!(offset_of!(MeasurementHeader, step), 0);
    assert_eq!(offset_of!(MeasurementHeader, measured_ns), 8);
    assert_eq!(offset_of!(MeasurementHeader, subsystem), 16);
    assert_eq!(offset_of!(MeasurementHeader, nx), 20);
    assert_eq!(offset_of!(MeasurementHeader, nu), 24);
    assert_eq!(offset_of!(MeasurementHeader, irregular), 28);
    assert_eq!(offset_of!(MeasurementHeader, coordinated), 32);
    assert_eq!(offset_of!(MeasurementHeader, host), 36);
}

#[test]
fn measurement_header_round_trip() {
    let a = MeasurementHeader {
        step: 0x0102_0304_0506_0708,
        measured_ns: 0x1112_1314_1516_1718,
        subsystem: 41,
        nx: 42,
        nu: 43,
        irregular: 44,
        coordinated: 45,
        host: 46,
    };
    let b = through_bytes(&a);
    assert_eq!(b.step, a.step);
    assert_eq!(b.measured_ns, a.measured_ns);
    assert_eq!(b.subsystem, a.subsystem);
    assert_eq!(b.nx, a.nx);
    assert_eq!(b.nu, a.nu);
    assert_eq!(b.irregular, a.irregular);
    assert_eq!(b.coordinated, a.coordinated);
    assert_eq!(b.host, a.host);
}

// ---------------------------------------------------------------------------------
// CommandHeader
//   step       u64   0..8
//   sent_ns    u64   8..16
//   subsystem  u32  16..20
//   source     u32  20..24
//   leaves     u32  24..28
//   host       u32  28..32
//   size 32 (a multiple of 8, no padding), align 8

#[test]
fn command_header_layout() {
    assert_eq!(size_of::<CommandHeader>(), 32);
    assert_eq!(align_of::<CommandHeader>(), 8);
    assert_eq!(offset_of!(CommandHeader, step), 0);
    assert_eq!(offset_of!(CommandHeader, sent_ns), 8);
    assert_eq!(offset_of!(CommandHeader, subsystem), 16);
    assert_eq!(offset_of!(CommandHeader, source), 20);
    assert_eq!(offset_of!(CommandHeader, leaves), 24);
    assert_eq!(offset_of!(CommandHeader, host), 28);
}

#[test]
fn command_header_round_trip() {
    let a = CommandHeader {
        step: 0x0102_0304_0506_0708,
        sent_ns: 0x1112_1314_1516_1718,
        subsystem: 51,
        source: 52,
        leaves: 53,
        host: 54,
    };
    let b = through_bytes(&a);
    assert_eq!(b.step, a.step);
    assert_eq!(b.sent_ns, a.sent_ns);
    assert_eq!(b.subsystem, a.subsystem);
    assert_eq!(b.source, a.source);
    assert_eq!(b.leaves, a.leaves);
    assert_eq!(b.host, a.host);
}

// ---------------------------------------------------------------------------------
// CommitHeader
//   step  u64  0..8
//   size 8, align 8

#[test]
fn commit_header_layout() {
    assert_eq!(size_of::<CommitHeader>(), 8);
    assert_eq!(align_of::<CommitHeader>(), 8);
    assert_eq!(offset_of!(CommitHeader, step), 0);
}

#[test]
fn commit_header_round_trip() {
    let a = CommitHeader {
        step: 0x0102_0304_0506_0708,
    };
    let b = through_bytes(&a);
    assert_eq!(b.step, a.step);
}

// ---------------------------------------------------------------------------------
// HelloMsg
//   sent_ns    u64   0..8
//   role       u32   8..12
//   subsystem  u32  12..16
//   pid        u32  16..20
//   flags      u32  20..24
//   step       u64  24..32 (24 is already a multiple of 8: no padding before it)
//   host       u32  32..36
//   (trailing padding 36..40, to a multiple of the alignment 8)
//   size 40, align 8

#[test]
fn hello_msg_layout() {
    assert_eq!(size_of::<HelloMsg>(), 40);
    assert_eq!(align_of::<HelloMsg>(), 8);
    assert_eq!(offset_of!(HelloMsg, sent_ns), 0);
    assert_eq!(offset_of!(HelloMsg, role), 8);
    assert_eq!(offset_of!(HelloMsg, subsystem), 12);
    assert_eq!(offset_of!(HelloMsg, pid), 16);
    assert_eq!(offset_of!(HelloMsg, flags), 20);
    assert_eq!(offset_of!(HelloMsg, step), 24);
    assert_eq!(offset_of!(HelloMsg, host), 32);
}

#[test]
fn hello_msg_round_trip() {
    let a = HelloMsg {
        sent_ns: 0x0102_0304_0506_0708,
        role: 61,
        subsystem: 62,
        pid: 63,
        flags: 64,
        step: 0x1112_1314_1516_1718,
        host: 65,
    };
    let b = through_bytes(&a);
    assert_eq!(b.sent_ns, a.sent_ns);
    assert_eq!(b.role, a.role);
    assert_eq!(b.subsystem, a.subsystem);
    assert_eq!(b.pid, a.pid);
    assert_eq!(b.flags, a.flags);
    assert_eq!(b.step, a.step);
    assert_eq!(b.host, a.host);
}

// ---------------------------------------------------------------------------------
// ControlMsg
//   step  u64   0..8
//   kind  u32   8..12
//   pid   u32  12..16
//   host  u32  16..20
//   (trailing padding 20..24, to a multiple of the alignment 8)
//   size 24, align 8

#[test]
fn control_msg_layout() {
    assert_eq!(size_of::<ControlMsg>(), 24);
    assert_eq!(align_of::<ControlMsg>(), 8);
    assert_eq!(offset_of!(ControlMsg, step), 0);
    assert_eq!(offset_of!(ControlMsg, kind), 8);
    assert_eq!(offset_of!(ControlMsg, pid), 12);
    assert_eq!(offset_of!(ControlMsg, host), 16);
}

#[test]
fn control_msg_round_trip() {
    let a = ControlMsg {
        step: 0x0102_0304_0506_0708,
        kind: 71,
        pid: 72,
        host: 73,
    };
    let b = through_bytes(&a);
    assert_eq!(b.step, a.step);
    assert_eq!(b.kind, a.kind);
    assert_eq!(b.pid, a.pid);
    assert_eq!(b.host, a.host);
}

// ---------------------------------------------------------------------------------
// `Zeroable`: `ports::send` starts a fixed-size message from all-zero bytes; for these
// all-integer messages that is every field 0, as `Default` gives.

#[test]
fn zeroed_fixed_messages_are_default() {
    // SAFETY: `HelloMsg: Zeroable` (all-zero bytes are a valid value).
    let z: HelloMsg = unsafe { std::mem::zeroed() };
    let d = HelloMsg::default();
    assert_eq!(
        (
            z.sent_ns,
            z.role,
            z.subsystem,
            z.pid,
            z.flags,
            z.step,
            z.host
        ),
        (
            d.sent_ns,
            d.role,
            d.subsystem,
            d.pid,
            d.flags,
            d.step,
            d.host
        )
    );
    // SAFETY: `ControlMsg: Zeroable`.
    let z: ControlMsg = unsafe { std::mem::zeroed() };
    let d = ControlMsg::default();
    assert_eq!(
        (z.step, z.kind, z.pid, z.host),
        (d.step, d.kind, d.pid, d.host)
    );
}
