// A caching CPU allocator for training. A training step allocates the same large activation
// and gradient buffers every step; glibc hands buffers above its mmap threshold (at most 32 MiB)
// back to the kernel on free, so every step page-faults them in again: on the small config at
// batch 64 that was a third of the step (system time 7.8 s of 21 s). This allocator keeps freed
// buffers of 128 KiB and more in size classes (1/8 of a power of two apart) and hands them out
// again; smaller ones go to malloc as before.
//
//   install_caching_cpu_allocator();   // once, before the first training step
//
// Buffers stay cached up to a cap (train::set_cpu_cache_limit_mb, default half the physical
// memory); freeing beyond it goes back to the system. Thread-safe. Tensors allocated before
// installation keep their allocator.
#pragma once

namespace dplan::train::detail {

/// Makes the caching allocator ATen's CPU allocator (idempotent; a cap of 0: no-op).
void install_caching_cpu_allocator();

}  // namespace dplan::train::detail
