//! Code-generation helpers the tasks' steps share.

/// `v`, kept in a register of its own: an empty `asm!` block that takes and returns it in an
/// `xmm` register, which LLVM can neither look through nor merge with another value. A task's
/// step passes its new state through it so that, in a loop of single steps, each value goes
/// straight to the next step's arithmetic: not packed with values that come later in the
/// step (which made the next step wait for them), and not through the stack as
/// `std::hint::black_box` sends it (a store and a load on the chain between steps). Figures:
/// docs/performance.md ("The environments").
#[inline(always)]
pub(crate) fn in_register(v: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        let mut v = v;
        // SAFETY: the block is empty; it only holds `v` in an xmm register.
        unsafe {
            std::arch::asm!(
                "/* {v} */",
                v = inout(xmm_reg) v,
                options(pure, nomem, nostack, preserves_flags)
            )
        };
        v
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        std::hint::black_box(v)
    }
}
