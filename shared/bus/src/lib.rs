//! The stack's bus: the messages of every service (`#[repr(C)]`, `ZeroCopySend`, so they live in
//! shared memory), their fixed-capacity containers, the service names, and the iceoryx2 layer
//! every process opens its streams through.

pub mod fixed;
pub mod ipc;
pub mod messages;
pub mod services;
