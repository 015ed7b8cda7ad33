//! The camera actor: V4L2 capture on a thread of its own (the kernel's calls block), frames
//! completed to JPEG and sent, timestamped, as `/camera/image/compressed` records.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use linuxvideo::format::{PixFormat, PixelFormat};
use linuxvideo::{CapabilityFlags, Device, Fract};
use rfidbot_msgs::{CameraFrame, Message, Record, topics};
use tokio::sync::{mpsc, watch};

use crate::jpeg;

/// Where the camera is and what to ask of it.
#[derive(Clone, Debug, PartialEq)]
pub struct DriverConfig {
    /// The device, e.g. `/dev/video0`.
    pub device: String,
    /// Frame width and height asked for (the driver may choose the nearest it has), pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Frames per second asked for.
    pub fps: u32,
    /// The first wait before trying again after a failure (it doubles, up to 8 s).
    pub retry: Duration,
}

impl DriverConfig {
    /// 640 × 480 at 10 frames a second from `device`.
    pub fn new(device: impl Into<String>) -> Self {
        DriverConfig {
            device: device.into(),
            width: 640,
            height: 480,
            fps: 10,
            retry: Duration::from_millis(500),
        }
    }
}

/// What happened to the camera.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// Capturing: the size and format the driver chose.
    Streaming {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The pixel format (`MJPG` or `JPEG`).
        format: String,
    },
    /// A frame that was not a JPEG (dropped).
    BadFrame(String),
}

/// The camera's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    /// Frames sent.
    pub frames: u64,
    /// Frames dropped as damaged.
    pub bad_frames: u64,
    /// Times the camera was opened again.
    pub reconnects: u64,
}

/// What the actor sends.
pub type Output = rfidbot_serial::Output<Event, Stats>;
/// The actor's notices.
pub type Notice = rfidbot_serial::Notice<Event, Stats>;

/// Runs the camera until `shutdown` turns true (or nobody listens): opens it, streams, and
/// on any failure reports it and tries again with backoff.
pub async fn run(config: DriverConfig, out: mpsc::Sender<Output>, mut shutdown: watch::Receiver<bool>) {
    let stop = Arc::new(AtomicBool::new(false));
    let thread_stop = stop.clone();
    let capture = std::thread::Builder::new()
        .name("camera".into())
        .spawn(move || capture(&config, &out, &thread_stop))
        .expect("a thread starts");
    // The capture thread blocks in the kernel between frames: it sees the flag at its next
    // frame or failure; the run does not wait for it longer than a frame or two.
    while !*shutdown.borrow() {
        if shutdown.changed().await.is_err() {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    for _ in 0..20 {
        if capture.is_finished() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
}

/// The capture loop, on its own thread.
fn capture(config: &DriverConfig, out: &mpsc::Sender<Output>, stop: &AtomicBool) {
    let mut wait = config.retry;
    let mut stats = Stats::default();
    let mut opened = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match open(config) {
            Err(reason) => {
                let notice = Notice::OpenFailed { port: config.device.clone(), reason };
                if out.blocking_send(Output::Notice(notice)).is_err() {
                    return;
                }
            }
            Ok((mut stream, event)) => {
                opened += 1;
                stats.reconnects = opened - 1;
                wait = config.retry;
                if out.blocking_send(Output::Notice(Notice::Session(event))).is_err() {
                    return;
                }
                let reason = stream_frames(&mut stream, out, stop, &mut stats);
                match reason {
                    None => return,
                    Some(reason) => {
                        if out.blocking_send(Output::Notice(Notice::Disconnected { reason })).is_err() {
                            return;
                        }
                    }
                }
            }
        }
        // Wait, watching the stop flag.
        let mut left = wait;
        while !left.is_zero() && !stop.load(Ordering::Relaxed) {
            let step = left.min(Duration::from_millis(50));
            std::thread::sleep(step);
            left -= step;
        }
        wait = rfidbot_serial::next_backoff(wait);
    }
}

/// Opens the camera and starts it streaming MJPEG (or JPEG).
fn open(config: &DriverConfig) -> Result<(linuxvideo::stream::ReadStream, Event), String> {
    let device = Device::open(&config.device).map_err(|e| explain_open(&config.device, &e))?;
    let caps = device.capabilities().map_err(|e| format!("{} is not a V4L2 device ({e})", config.device))?;
    if !caps.device_capabilities().contains(CapabilityFlags::VIDEO_CAPTURE) {
        return Err(format!("{} ({}) cannot capture video", config.device, caps.card()));
    }
    let capture =
        device.video_capture(PixFormat::new(config.width, config.height, PixelFormat::MJPG)).map_err(
            |e| format!("{}: cannot set {}×{} MJPEG: {e}", config.device, config.width, config.height),
        )?;
    let (width, height, pf) = {
        let f = capture.format();
        (f.width(), f.height(), f.pixel_format())
    };
    if pf != PixelFormat::MJPG && pf != PixelFormat::JPEG {
        return Err(format!(
            "{} offers {pf}, not MJPEG: rfidbot records compressed frames only (choose a camera or mode with MJPEG)",
            config.device
        ));
    }
    // Not every driver lets the rate be chosen; the frames come at the driver's then.
    let _ = capture.set_frame_interval(Fract::new(1, config.fps.max(1)));
    let stream =
        capture.into_stream().map_err(|e| format!("{}: cannot start streaming: {e}", config.device))?;
    Ok((stream, Event::Streaming { width, height, format: pf.to_string() }))
}

/// What to tell the user when the device does not open.
fn explain_open(device: &str, e: &std::io::Error) -> String {
    // ENOTTY: the file opened but does not answer V4L2's requests.
    if e.raw_os_error() == Some(25) {
        return format!("{device} is not a V4L2 device (it does not answer VIDIOC_QUERYCAP)");
    }
    match e.kind() {
        std::io::ErrorKind::NotFound => format!("no camera at {device} (is it plugged in? `ls /dev/video*`)"),
        std::io::ErrorKind::PermissionDenied => {
            format!("cannot open {device}: permission denied (add the user to the `video` group)")
        }
        _ => format!("cannot open {device}: {e}"),
    }
}

/// Streams until the camera fails (returns why) or the run stops (returns `None`).
fn stream_frames(
    stream: &mut linuxvideo::stream::ReadStream,
    out: &mpsc::Sender<Output>,
    stop: &AtomicBool,
    stats: &mut Stats,
) -> Option<String> {
    let mut last_stats = std::time::Instant::now();
    loop {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let frame = stream.dequeue(|buf| {
            if buf.is_error() {
                return Ok(Err("the driver flagged the frame as damaged".to_string()));
            }
            Ok(jpeg::complete(&buf).map_err(|e| e.to_string()))
        });
        let time = rfidbot_serial::now();
        let sent = match frame {
            Err(e) => return Some(format!("capture failed: {e}")),
            Ok(Err(why)) => {
                stats.bad_frames += 1;
                out.blocking_send(Output::Notice(Notice::Session(Event::BadFrame(why))))
            }
            Ok(Ok(data)) => {
                stats.frames += 1;
                let frame = CameraFrame { format: "jpeg".into(), data };
                out.blocking_send(Output::Record(Record::new(
                    time,
                    topics::CAMERA,
                    Message::CameraFrame(frame),
                )))
            }
        };
        if sent.is_err() {
            return None;
        }
        if last_stats.elapsed() >= Duration::from_secs(1) {
            last_stats = std::time::Instant::now();
            if out.blocking_send(Output::Notice(Notice::Stats(*stats))).is_err() {
                return None;
            }
        }
    }
}
