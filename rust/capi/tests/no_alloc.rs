//! The step calls do not allocate: a counting global allocator sees none
//! over a thousand closed-loop samples through the C ABI (creation may).

// Tests call the ABI as C does: `&mut x` where C writes `&x`.
#![allow(clippy::borrow_as_ptr)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ptr;

use pneuctl::*;

struct Counting;

thread_local! {
    // Counted on the measuring thread only, while armed: the test harness's
    // own threads allocate whenever they like (a process-wide counter saw
    // 4 allocations in about 1 run of 8). `const` initialisers: touching
    // these from inside the allocator neither allocates nor recurses.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note_allocation() {
    let _ = ARMED.try_with(|armed| {
        if armed.get() {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: the caller's layout, forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: the caller's layout, forwarded.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: `p` came from this allocator with `layout`, as the caller guarantees.
        unsafe { System.realloc(p, layout, new_size) }
    }
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        // SAFETY: `p` came from `alloc` with this layout.
        unsafe { System.dealloc(p, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_closed_loop_allocates_nothing() {
    let ok = PneuctlStatus::Ok;
    let (mut p, mut c, mut o, mut sn, mut plant, mut x_ref) =
        (ptr::null_mut(), ptr::null_mut(), ptr::null_mut(), ptr::null_mut(), ptr::null_mut(), ptr::null_mut());
    let mut spec = PneuctlSensorSpec {
        pressure_noise: 0.0,
        pressure_resolution: 0.0,
        encoder_resolution: 0.0,
        velocity_cutoff: 0.0,
        force_noise: 0.0,
        force_resolution: 0.0,
        delay: 0,
        seed: 0,
    };
    // SAFETY: valid pointers throughout.
    unsafe {
        assert_eq!(pneuctl_params_new(ptr::null(), ptr::null(), 0, ptr::null_mut(), 0, &mut p), ok);
        assert_eq!(pneuctl_smc_new(p, ptr::null(), ptr::null(), 0, ptr::null_mut(), 0, &mut c), ok);
        assert_eq!(pneuctl_position_new(p, 20.0, ptr::null_mut(), 0, &mut o), ok);
        assert_eq!(pneuctl_sensor_spec_default(&mut spec), ok);
        spec.pressure_noise = 200.0;
        spec.delay = 1;
        assert_eq!(pneuctl_sensors_new(&spec, 1e-3, ptr::null_mut(), 0, &mut sn), ok);
        assert_eq!(pneuctl_plant_new(p, 1e-4, ptr::null(), ptr::null_mut(), 0, &mut plant), ok);
        assert_eq!(pneuctl_plant_set_valve_lag(plant, 1.6e-3), ok);
        assert_eq!(pneuctl_reference_sine(0.04, 0.5, 0.0, 0.0, ptr::null_mut(), 0, &mut x_ref), ok);
        ALLOCATIONS.with(|c| c.set(0));
        ARMED.with(|a| a.set(true));
        let (mut s, mut m, mut f_meas, mut r) =
            (PneuctlState { x: 0.0, v: 0.0, p_a: 0.0, p_b: 0.0 }, 0.0_f64, 0.0, [0.0; 4]);
        for i in 0..1000 {
            let t = f64::from(i) * 1e-3;
            let mut ms = s;
            let (mut f_d, mut df_d, mut area, mut applied, mut f) = (0.0, 0.0, [0.0; 2], [0.0; 2], 0.0);
            assert_eq!(pneuctl_plant_state(plant, &mut s, ptr::null_mut()), ok);
            assert_eq!(pneuctl_sensors_measure(sn, &s, 0.0, &mut ms, &mut f_meas), ok);
            assert_eq!(pneuctl_reference_eval(x_ref, t, r.as_mut_ptr()), ok);
            assert_eq!(pneuctl_position_step(o, &ms, r.as_ptr(), &mut f_d, &mut df_d), ok);
            assert_eq!(pneuctl_smc_step(c, &ms, f_d, df_d, 8000.0, 0.0, area.as_mut_ptr()), ok);
            assert_eq!(pneuctl_sensors_delay_command(sn, area.as_ptr(), applied.as_mut_ptr()), ok);
            assert_eq!(pneuctl_force(p, &s, &mut f), ok);
            assert_eq!(pneuctl_plant_step(plant, applied[0], applied[1], 0.0, 10, ptr::null_mut()), ok);
            m = m.max(ms.x.abs());
        }
        ARMED.with(|a| a.set(false));
        assert_eq!(ALLOCATIONS.with(Cell::get), 0, "the step calls allocated");
        assert!(m > 0.02, "the loop moved the piston (max |x| = {m} m)");
        pneuctl_reference_destroy(x_ref);
        pneuctl_plant_destroy(plant);
        pneuctl_sensors_destroy(sn);
        pneuctl_position_destroy(o);
        pneuctl_smc_destroy(c);
        pneuctl_params_destroy(p);
    }
}

#[test]
fn the_counter_sees_allocations_on_its_thread() {
    ALLOCATIONS.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let v = std::hint::black_box(vec![1.0_f64; 16]);
    ARMED.with(|a| a.set(false));
    assert_eq!(v.len(), 16);
    assert!(ALLOCATIONS.with(Cell::get) >= 1, "the counter missed an allocation");
}
