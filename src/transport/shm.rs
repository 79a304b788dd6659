//! iceoryx2 publisher and subscriber of frames, and the results service.
//!
//! Services of a stream named `N`:
//! - `planemvs/N/frames` — publish-subscribe, payload `[u8]`, user header [`FrameHeader`];
//! - `planemvs/N/frames_evt` — event: the publisher notifies after every `send`, so the subscriber
//!   sleeps in `timed_wait` instead of polling or spinning;
//! - `planemvs/N/control` — event, subscriber → publisher: "ready" once its ports exist, "done" after
//!   it has drained the end-of-stream marker (lossless mode handshake, below);
//! - `planemvs/N/results` (+ `_evt`) — publish-subscribe of per-frame results as UTF-8 JSON.
//!
//! # Overflow policy and why lossless needs a handshake
//! Real-time mode: safe overflow on, subscriber buffer 2: the newest frame wins, and skipped frames
//! show as gaps in the frame ids, which the subscriber counts. Lossless mode: safe overflow off and
//! `RetryUntilDelivered`, so the publisher blocks instead of overwriting. That alone is not lossless:
//! (1) samples sent before the subscriber's port is connected go to nobody, and (2) a sample still
//! queued when the publisher process exits lives in the publisher's data segment and is gone with
//! it — a back-to-back run of 3,000 frames ends with the last few dozen still queued, which is how
//! a plain test lost 61 frames. So in lossless mode the publisher waits for the subscriber's "ready"
//! before the first frame and, after the end-of-stream marker, for its "done" before dropping its
//! ports. Every port is created in the thread that uses it (`ipc::Service` ports are `!Send`).

use super::wire::{self, FrameHeader, WireError};
use crate::frame::PosedFrame;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Errors of the shared-memory transport.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    /// Creating a node, service or port failed (e.g. the other side uses another mode).
    #[error("iceoryx2 {what} for `{service}`: {message}")]
    Setup {
        /// What was being created.
        what: &'static str,
        /// The service.
        service: String,
        /// The library's error.
        message: String,
    },
    /// Sending, loaning or receiving failed.
    #[error("iceoryx2 {what} on `{service}`: {message}")]
    Io {
        /// The operation.
        what: &'static str,
        /// The service.
        service: String,
        /// The library's error.
        message: String,
    },
    /// The other side did not answer in time.
    #[error("no {what} on `{service}` within {timeout:?}")]
    Timeout {
        /// What was awaited.
        what: &'static str,
        /// The service.
        service: String,
        /// How long we waited.
        timeout: Duration,
    },
}

/// Delivery policy, which both sides of a stream must share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Delivery {
    /// Latest frame wins; skipped frames are counted.
    Realtime,
    /// Every frame is delivered; the publisher blocks when the subscriber is behind.
    Lossless,
}

/// Service names of one stream.
#[derive(Debug, Clone)]
pub struct ServiceNames {
    /// Frames pub-sub.
    pub frames: String,
    /// Frames event.
    pub frames_event: String,
    /// Subscriber → publisher control event.
    pub control: String,
    /// Results pub-sub.
    pub results: String,
    /// Results event.
    pub results_event: String,
}

impl ServiceNames {
    /// Names of stream `name`.
    pub fn new(name: &str) -> Self {
        Self {
            frames: format!("planemvs/{name}/frames"),
            frames_event: format!("planemvs/{name}/frames_evt"),
            control: format!("planemvs/{name}/control"),
            results: format!("planemvs/{name}/results"),
            results_event: format!("planemvs/{name}/results_evt"),
        }
    }
}

/// Largest frame payload a publisher starts with (1920×1080 RGB + f32 depth); larger frames grow
/// the segment (power-of-two allocation).
const INITIAL_MAX_PAYLOAD: usize = 640 * 480 * 7;
/// Subscriber queue length in lossless mode.
const LOSSLESS_BUFFER: usize = 8;
/// Subscriber queue length in real-time mode ("latest wins" with a little slack).
const REALTIME_BUFFER: usize = 2;
/// Control event ids.
const EVENT_READY: usize = 1;
const EVENT_DONE: usize = 2;

fn setup<'a, E: std::fmt::Debug>(
    what: &'static str,
    service: &'a str,
) -> impl FnOnce(E) -> TransportError + 'a {
    move |e| TransportError::Setup {
        what,
        service: service.to_string(),
        message: format!("{e:?}"),
    }
}

fn io<'a, E: std::fmt::Debug>(
    what: &'static str,
    service: &'a str,
) -> impl FnOnce(E) -> TransportError + 'a {
    move |e| TransportError::Io {
        what,
        service: service.to_string(),
        message: format!("{e:?}"),
    }
}

/// Silences iceoryx2's "no config file" warning (once per process).
pub fn quiet_logs() {
    set_log_level(LogLevel::Error);
}

fn node(name: &str) -> Result<Node<ipc::Service>, TransportError> {
    quiet_logs();
    let node_name: NodeName = name.try_into().map_err(setup("node name", name))?;
    NodeBuilder::new()
        .name(&node_name)
        // planemvs handles SIGINT/SIGTERM itself (clean pipeline shutdown).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(setup("node", name))
}

type FrameService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    ipc::Service,
    [u8],
    FrameHeader,
>;
type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn frame_service(
    node: &Node<ipc::Service>,
    name: &str,
    delivery: Delivery,
) -> Result<FrameService, TransportError> {
    let service_name: ServiceName = name.try_into().map_err(setup("service name", name))?;
    node.service_builder(&service_name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(delivery == Delivery::Realtime)
        .subscriber_max_buffer_size(LOSSLESS_BUFFER)
        .history_size(0)
        .max_publishers(4)
        .max_subscribers(4)
        .open_or_create()
        .map_err(setup(
            "frames service (both sides must use the same --lossless setting)",
            name,
        ))
}

fn event_service(node: &Node<ipc::Service>, name: &str) -> Result<EventService, TransportError> {
    let service_name: ServiceName = name.try_into().map_err(setup("service name", name))?;
    node.service_builder(&service_name)
        .event()
        .open_or_create()
        .map_err(setup("event service", name))
}

/// Publishes frames. Create it in the thread that uses it.
pub struct FramePublisher {
    names: ServiceNames,
    delivery: Delivery,
    _node: Node<ipc::Service>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], FrameHeader>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    control: iceoryx2::port::listener::Listener<ipc::Service>,
    last_id: u64,
}

impl FramePublisher {
    /// Opens (or creates) the services of stream `name` and a publisher on them.
    pub fn create(name: &str, delivery: Delivery) -> Result<Self, TransportError> {
        let names = ServiceNames::new(name);
        let node = node(&format!("planemvs_pub_{}", std::process::id()))?;
        let frames = frame_service(&node, &names.frames, delivery)?;
        let strategy = match delivery {
            Delivery::Realtime => BackpressureStrategy::DiscardData,
            Delivery::Lossless => BackpressureStrategy::RetryUntilDelivered,
        };
        let publisher = frames
            .publisher_builder()
            .initial_max_slice_len(INITIAL_MAX_PAYLOAD)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(strategy)
            .create()
            .map_err(setup("publisher", &names.frames))?;
        let notifier = event_service(&node, &names.frames_event)?
            .notifier_builder()
            .create()
            .map_err(setup("notifier", &names.frames_event))?;
        let control = event_service(&node, &names.control)?
            .listener_builder()
            .create()
            .map_err(setup("listener", &names.control))?;
        Ok(Self {
            names,
            delivery,
            _node: node,
            publisher,
            notifier,
            control,
            last_id: 0,
        })
    }

    /// Waits until a subscriber has announced itself (lossless mode needs this before the first
    /// frame). Returns an error after `timeout`.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> Result<(), TransportError> {
        let deadline = Instant::now() + timeout;
        loop {
            let mut ready = false;
            self.control
                .timed_wait(
                    |id| ready |= id.id.as_value() == EVENT_READY,
                    Duration::from_millis(50),
                )
                .map_err(io("control wait", &self.names.control))?;
            if ready {
                self.publisher
                    .update_connections()
                    .map_err(io("connect", &self.names.frames))?;
                return Ok(());
            }
            if Instant::now() >= deadline {
                return Err(TransportError::Timeout {
                    what: "subscriber",
                    service: self.names.frames.clone(),
                    timeout,
                });
            }
        }
    }

    /// Publishes one frame (colour and depth copied once into the loaned shared memory). Returns the
    /// number of subscribers it reached.
    pub fn publish(&mut self, frame: &PosedFrame) -> Result<usize, TransportError> {
        let (mut header, len) = FrameHeader::for_frame(frame);
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(io("loan", &self.names.frames))?;
        wire::write_payload(frame, sample.payload_mut());
        header.send_time_ns = wire::wall_clock_ns();
        *sample.user_header_mut() = header;
        let reached = sample.send().map_err(io("send", &self.names.frames))?;
        self.notifier
            .notify()
            .map_err(io("notify", &self.names.frames_event))?;
        self.last_id = frame.id;
        Ok(reached)
    }

    /// Publishes a raw header and payload as they are (for tests of malformed input).
    pub fn publish_raw(
        &mut self,
        header: FrameHeader,
        payload: &[u8],
    ) -> Result<usize, TransportError> {
        let mut sample = self
            .publisher
            .loan_slice(payload.len().max(1))
            .map_err(io("loan", &self.names.frames))?;
        sample.payload_mut()[..payload.len()].copy_from_slice(payload);
        *sample.user_header_mut() = header;
        let reached = sample.send().map_err(io("send", &self.names.frames))?;
        self.notifier
            .notify()
            .map_err(io("notify", &self.names.frames_event))?;
        Ok(reached)
    }

    /// Sends the end-of-stream marker; in lossless mode waits (up to `timeout`) until a subscriber
    /// has drained it, so no queued frame dies with this publisher.
    pub fn finish(mut self, timeout: Duration) -> Result<(), TransportError> {
        let last = self.last_id;
        self.publish_raw(FrameHeader::end_of_stream(last), &[])?;
        if self.delivery == Delivery::Lossless {
            let deadline = Instant::now() + timeout;
            loop {
                let mut done = false;
                self.control
                    .timed_wait(
                        |id| done |= id.id.as_value() == EVENT_DONE,
                        Duration::from_millis(50),
                    )
                    .map_err(io("control wait", &self.names.control))?;
                if done {
                    break;
                }
                if Instant::now() >= deadline {
                    return Err(TransportError::Timeout {
                        what: "end-of-stream acknowledgement",
                        service: self.names.frames.clone(),
                        timeout,
                    });
                }
            }
        }
        Ok(())
    }
}

/// What a subscriber took off the wire.
#[derive(Debug)]
pub enum Received {
    /// A valid frame with its wall-clock send and receive times (ns).
    Frame {
        /// The frame.
        frame: Box<PosedFrame>,
        /// Publisher's send time.
        send_time_ns: i64,
        /// Our receive time.
        receive_time_ns: i64,
    },
    /// A sample that failed validation (counted by the caller; the subscriber goes on).
    Malformed(WireError),
    /// The publisher ended its stream after frame `last_id`.
    EndOfStream {
        /// Last frame id of that stream.
        last_id: u64,
    },
}

/// Subscribes to frames. Create it in the thread that uses it.
pub struct FrameSubscriber {
    names: ServiceNames,
    _node: Node<ipc::Service>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], FrameHeader>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    control: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl FrameSubscriber {
    /// Opens (or creates) stream `name` and announces this subscriber ("ready").
    pub fn create(name: &str, delivery: Delivery) -> Result<Self, TransportError> {
        let names = ServiceNames::new(name);
        let node = node(&format!("planemvs_sub_{}", std::process::id()))?;
        let frames = frame_service(&node, &names.frames, delivery)?;
        let buffer = match delivery {
            Delivery::Realtime => REALTIME_BUFFER,
            Delivery::Lossless => LOSSLESS_BUFFER,
        };
        let subscriber = frames
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(setup("subscriber", &names.frames))?;
        let listener = event_service(&node, &names.frames_event)?
            .listener_builder()
            .create()
            .map_err(setup("listener", &names.frames_event))?;
        let control = event_service(&node, &names.control)?
            .notifier_builder()
            .create()
            .map_err(setup("notifier", &names.control))?;
        let sub = Self {
            names,
            _node: node,
            subscriber,
            listener,
            control,
        };
        sub.announce()?;
        Ok(sub)
    }

    /// Tells publishers that this subscriber is connected (sent at creation; call again when a new
    /// publisher may be waiting).
    pub fn announce(&self) -> Result<(), TransportError> {
        self.control
            .notify_with_custom_event_id(EventId::new(EVENT_READY))
            .map_err(io("notify", &self.names.control))?;
        Ok(())
    }

    /// Acknowledges an end-of-stream marker (lets a lossless publisher exit).
    pub fn acknowledge_end(&self) -> Result<(), TransportError> {
        self.control
            .notify_with_custom_event_id(EventId::new(EVENT_DONE))
            .map_err(io("notify", &self.names.control))?;
        Ok(())
    }

    /// Sleeps until the publisher notifies (or `timeout`), then drains every queued sample. When
    /// nothing arrived, re-announces this subscriber: a publisher that started after our first
    /// "ready" is waiting for one.
    pub fn wait(&self, timeout: Duration) -> Result<Vec<Received>, TransportError> {
        if !self
            .subscriber
            .has_samples()
            .map_err(io("poll", &self.names.frames))?
        {
            self.listener
                .timed_wait(|_| {}, timeout)
                .map_err(io("wait", &self.names.frames_event))?;
        }
        if !self
            .subscriber
            .has_samples()
            .map_err(io("poll", &self.names.frames))?
        {
            self.announce()?;
            return Ok(Vec::new());
        }

        let mut out = Vec::new();
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(io("receive", &self.names.frames))?
        {
            let header = *sample.user_header();
            if header.is_end_of_stream() {
                out.push(Received::EndOfStream {
                    last_id: header.frame_id,
                });
                continue;
            }
            let receive_time_ns = wire::wall_clock_ns();

            out.push(match wire::decode(&header, sample.payload()) {
                Ok(frame) => Received::Frame {
                    frame: Box::new(frame),
                    send_time_ns: header.send_time_ns,
                    receive_time_ns,
                },
                Err(e) => Received::Malformed(e),
            });
        }
        Ok(out)
    }
}

/// Publishes per-frame results (JSON) for other processes. Its ports are thread-safe
/// (`ipc_threadsafe`), so it can live in the pipeline's sink thread.
pub struct ResultPublisher {
    names: ServiceNames,
    _node: Node<ipc_threadsafe::Service>,
    publisher: iceoryx2::port::publisher::Publisher<ipc_threadsafe::Service, [u8], u64>,
    notifier: iceoryx2::port::notifier::Notifier<ipc_threadsafe::Service>,
}

impl ResultPublisher {
    /// Opens (or creates) the results service of stream `name`.
    pub fn create(name: &str) -> Result<Self, TransportError> {
        let names = ServiceNames::new(name);
        quiet_logs();
        let node_name: NodeName = "planemvs_results"
            .try_into()
            .map_err(setup("node name", name))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc_threadsafe::Service>()
            .map_err(setup("node", name))?;
        let service_name: ServiceName = names
            .results
            .as_str()
            .try_into()
            .map_err(setup("service name", &names.results))?;
        let service = node
            .service_builder(&service_name)
            .publish_subscribe::<[u8]>()
            .user_header::<u64>()
            .enable_safe_overflow(true)
            .history_size(0)
            .open_or_create()
            .map_err(setup("results service", &names.results))?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(64 * 1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(setup("publisher", &names.results))?;
        let event_name: ServiceName = names
            .results_event
            .as_str()
            .try_into()
            .map_err(setup("service name", &names.results_event))?;
        let notifier = node
            .service_builder(&event_name)
            .event()
            .open_or_create()
            .map_err(setup("event service", &names.results_event))?
            .notifier_builder()
            .create()
            .map_err(setup("notifier", &names.results_event))?;
        Ok(Self {
            names,
            _node: node,
            publisher,
            notifier,
        })
    }

    /// Publishes one result document (the user header carries the frame id).
    pub fn publish(&self, frame_id: u64, json: &str) -> Result<(), TransportError> {
        let bytes = json.as_bytes();
        let mut sample = self
            .publisher
            .loan_slice(bytes.len().max(1))
            .map_err(io("loan", &self.names.results))?;
        sample.payload_mut()[..bytes.len()].copy_from_slice(bytes);
        *sample.user_header_mut() = frame_id;
        sample.send().map_err(io("send", &self.names.results))?;
        self.notifier
            .notify()
            .map_err(io("notify", &self.names.results_event))?;
        Ok(())
    }
}
