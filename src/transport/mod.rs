//! Shared-memory transport (iceoryx2): the versioned wire format of a posed frame ([`wire`]) and
//! the publisher / subscriber of frames and results ([`shm`]). Nothing else in the crate imports
//! iceoryx2; frames cross this boundary through one validating [`wire::decode`].

pub mod shm;
pub mod wire;

pub use shm::{
    Delivery, FramePublisher, FrameSubscriber, Received, ResultPublisher, ServiceNames,
    TransportError,
};
pub use wire::{FrameHeader, WireError};
