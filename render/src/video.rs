//! Video and image-sequence output: MP4 (H.264 from the in-process `openh264` encoder with its
//! bundled source, muxed by the pure-Rust `muxide`), animated GIF (`gif`), and numbered PNG
//! frames. [`open_writer`] picks by extension: `.mp4`, `.gif`, or a directory for PNGs.

use std::path::{Path, PathBuf};

use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate, RateControlMode};
use openh264::formats::{RgbaSliceU8, YUVBuffer};
use openh264::OpenH264API;

use crate::error::{input, io, RenderError};
use crate::image::RgbaImage;

/// Output settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoOptions {
    /// Frames per second.
    pub fps: f64,
    /// H.264 target bitrate (bits per second).
    pub bitrate_bps: u32,
}

impl Default for VideoOptions {
    fn default() -> Self {
        VideoOptions {
            fps: 30.0,
            bitrate_bps: 4_000_000,
        }
    }
}

/// What a writer produced.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoStats {
    /// Frames written.
    pub frames: u64,
    /// Duration (frames / fps).
    pub duration_s: f64,
    /// Where.
    pub path: PathBuf,
}

/// A sink of frames.
pub trait VideoWriter {
    /// Append a frame (all frames must have the writer's size).
    fn push(&mut self, frame: &RgbaImage) -> Result<(), RenderError>;
    /// Close the file.
    fn finish(self: Box<Self>) -> Result<VideoStats, RenderError>;
}

/// Open the writer that fits `path`: `.mp4`, `.gif`, or a directory (PNG frames).
pub fn open_writer(
    path: &Path,
    width: u32,
    height: u32,
    opt: VideoOptions,
) -> Result<Box<dyn VideoWriter>, RenderError> {
    if !(opt.fps.is_finite() && opt.fps > 0.0 && opt.fps <= 240.0) {
        return Err(input(
            "fps",
            format!("must lie in (0, 240], got {}", opt.fps),
        ));
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("mp4") => Ok(Box::new(Mp4Writer::create(path, [width, height], opt)?)),
        Some("gif") => Ok(Box::new(GifWriter::create(path, [width, height], opt)?)),
        Some(other) => Err(input(
            "output",
            format!("`.{other}`: write .mp4, .gif or a directory for PNG frames"),
        )),
        None => Ok(Box::new(PngFrames::create(path, width, height, opt)?)),
    }
}

fn enc_err(format: &'static str, e: impl std::fmt::Display) -> RenderError {
    RenderError::Encode {
        format,
        message: e.to_string(),
    }
}

fn check_size(img: &RgbaImage, w: u32, h: u32) -> Result<(), RenderError> {
    if img.width != w || img.height != h {
        return Err(input(
            "frame",
            format!("{}x{} frame for a {w}x{h} video", img.width, img.height),
        ));
    }
    Ok(())
}

/// Does an Annex-B H.264 access unit hold an IDR slice (NAL type 5)?
pub fn is_idr(annex_b: &[u8]) -> bool {
    let mut i = 0;
    while i + 3 < annex_b.len() {
        if annex_b[i] == 0 && annex_b[i + 1] == 0 && annex_b[i + 2] == 1 {
            if annex_b[i + 3] & 0x1f == 5 {
                return true;
            }
            i += 3;
        } else {
            i += 1;
        }
    }
    false
}

/// H.264 in MP4.
pub struct Mp4Writer {
    encoder: Encoder,
    muxer: muxide::api::Muxer<std::io::BufWriter<std::fs::File>>,
    yuv: YUVBuffer,
    width: u32,
    height: u32,
    fps: f64,
    frames: u64,
    path: PathBuf,
    /// The raw Annex-B stream as encoded (kept for tests and checks).
    annex_b: Option<Vec<u8>>,
}

impl Mp4Writer {
    /// Create `path` for `width` × `height` (both even) at `opt`.
    pub fn create(path: &Path, size: [u32; 2], opt: VideoOptions) -> Result<Self, RenderError> {
        let [width, height] = size;
        if width % 2 != 0 || height % 2 != 0 || width < 16 || height < 16 {
            return Err(input(
                "size",
                format!("{width}x{height}: H.264 needs even sides of at least 16 px"),
            ));
        }
        let config = EncoderConfig::new()
            .bitrate(BitRate::from_bps(opt.bitrate_bps))
            .max_frame_rate(FrameRate::from_hz(opt.fps as f32))
            // Buffer-based control adjusts quality to the bitrate without dropping frames
            // (every rendered frame must reach the file).
            .rate_control_mode(RateControlMode::Bufferbased)
            .skip_frames(false);
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| enc_err("mp4", e))?;
        let file = crate::image::fresh_file(path).map_err(|e| io(path, e))?;
        let muxer = muxide::api::MuxerBuilder::new(std::io::BufWriter::new(file))
            .video(muxide::api::VideoCodec::H264, width, height, opt.fps)
            .build()
            .map_err(|e| enc_err("mp4", e))?;
        Ok(Mp4Writer {
            encoder,
            muxer,
            yuv: YUVBuffer::new(width as usize, height as usize),
            width,
            height,
            fps: opt.fps,
            frames: 0,
            path: path.to_path_buf(),
            annex_b: None,
        })
    }

    /// Keep a copy of the Annex-B stream (see [`Mp4Writer::take_annex_b`]).
    pub fn keep_annex_b(&mut self) {
        self.annex_b = Some(Vec::new());
    }

    /// The kept Annex-B stream.
    pub fn take_annex_b(&mut self) -> Option<Vec<u8>> {
        self.annex_b.take()
    }

    /// Finish and return the stats (also what `VideoWriter::finish` does).
    pub fn close(self) -> Result<VideoStats, RenderError> {
        self.muxer.finish().map_err(|e| enc_err("mp4", e))?;
        Ok(VideoStats {
            frames: self.frames,
            duration_s: self.frames as f64 / self.fps,
            path: self.path,
        })
    }
}

impl VideoWriter for Mp4Writer {
    fn push(&mut self, frame: &RgbaImage) -> Result<(), RenderError> {
        check_size(frame, self.width, self.height)?;
        self.yuv.read_rgba8(RgbaSliceU8::new(
            &frame.data,
            (self.width as usize, self.height as usize),
        ));
        // A keyframe every 2 s keeps seeking cheap.
        let gop = (2.0 * self.fps).round().max(1.0) as u64;
        if self.frames > 0 && self.frames.is_multiple_of(gop) {
            self.encoder.force_intra_frame();
        }
        let bits = self
            .encoder
            .encode(&self.yuv)
            .map_err(|e| enc_err("mp4", e))?
            .to_vec();
        if bits.is_empty() {
            return Err(enc_err("mp4", "the encoder skipped a frame"));
        }
        if let Some(a) = &mut self.annex_b {
            a.extend_from_slice(&bits);
        }
        let pts = self.frames as f64 / self.fps;
        self.muxer
            .write_video(pts, &bits, is_idr(&bits))
            .map_err(|e| enc_err("mp4", e))?;
        self.frames += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<VideoStats, RenderError> {
        (*self).close()
    }
}

/// Animated GIF (palette per frame, NeuQuant).
pub struct GifWriter {
    encoder: gif::Encoder<std::io::BufWriter<std::fs::File>>,
    width: u32,
    height: u32,
    delay_cs: u16,
    fps: f64,
    frames: u64,
    path: PathBuf,
}

impl GifWriter {
    /// Create `path`.
    pub fn create(path: &Path, size: [u32; 2], opt: VideoOptions) -> Result<Self, RenderError> {
        let [width, height] = size;
        if width > u16::MAX as u32 || height > u16::MAX as u32 {
            return Err(input("size", "GIF sides must be below 65536 px"));
        }
        let file = crate::image::fresh_file(path).map_err(|e| io(path, e))?;
        let mut encoder = gif::Encoder::new(
            std::io::BufWriter::new(file),
            width as u16,
            height as u16,
            &[],
        )
        .map_err(|e| enc_err("gif", e))?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| enc_err("gif", e))?;
        Ok(GifWriter {
            encoder,
            width,
            height,
            delay_cs: (100.0 / opt.fps).round().max(1.0) as u16,
            fps: opt.fps,
            frames: 0,
            path: path.to_path_buf(),
        })
    }
}

impl VideoWriter for GifWriter {
    fn push(&mut self, frame: &RgbaImage) -> Result<(), RenderError> {
        check_size(frame, self.width, self.height)?;
        let mut px = frame.data.clone();
        let mut f = gif::Frame::from_rgba_speed(self.width as u16, self.height as u16, &mut px, 10);
        f.delay = self.delay_cs;
        self.encoder
            .write_frame(&f)
            .map_err(|e| enc_err("gif", e))?;
        self.frames += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<VideoStats, RenderError> {
        let s = *self;
        drop(s.encoder);
        Ok(VideoStats {
            frames: s.frames,
            duration_s: s.frames as f64 / s.fps,
            path: s.path,
        })
    }
}

/// Numbered PNG frames in a directory (`frame_00000.png`, …).
pub struct PngFrames {
    dir: PathBuf,
    width: u32,
    height: u32,
    fps: f64,
    frames: u64,
}

impl PngFrames {
    /// Create the directory.
    pub fn create(
        dir: &Path,
        width: u32,
        height: u32,
        opt: VideoOptions,
    ) -> Result<Self, RenderError> {
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        Ok(PngFrames {
            dir: dir.to_path_buf(),
            width,
            height,
            fps: opt.fps,
            frames: 0,
        })
    }
}

impl VideoWriter for PngFrames {
    fn push(&mut self, frame: &RgbaImage) -> Result<(), RenderError> {
        check_size(frame, self.width, self.height)?;
        frame.write_png(&self.dir.join(format!("frame_{:05}.png", self.frames)))?;
        self.frames += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<VideoStats, RenderError> {
        Ok(VideoStats {
            frames: self.frames,
            duration_s: self.frames as f64 / self.fps,
            path: self.dir,
        })
    }
}

/// A writer running on its own thread: `push` hands frames over a bounded channel, so rendering
/// the next frame overlaps encoding the last (on two cores the pipeline runs at the slower of
/// the two rates instead of their sum).
pub struct BackgroundWriter {
    tx: Option<std::sync::mpsc::SyncSender<RgbaImage>>,
    handle: Option<std::thread::JoinHandle<Result<VideoStats, RenderError>>>,
}

impl BackgroundWriter {
    /// Open `path` (as [`open_writer`]) on a new thread.
    pub fn open(
        path: &Path,
        width: u32,
        height: u32,
        opt: VideoOptions,
    ) -> Result<Self, RenderError> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<RgbaImage>(4);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), RenderError>>();
        let path = path.to_path_buf();
        let handle = std::thread::spawn(move || {
            let mut w = match open_writer(&path, width, height, opt) {
                Ok(w) => {
                    let _ = ready_tx.send(Ok(()));
                    w
                }
                Err(e) => {
                    let msg = e.to_string();
                    let _ = ready_tx.send(Err(e));
                    return Err(RenderError::Encode {
                        format: "video",
                        message: msg,
                    });
                }
            };
            for frame in rx {
                w.push(&frame)?;
            }
            w.finish()
        });
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(BackgroundWriter {
                tx: Some(tx),
                handle: Some(handle),
            }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(RenderError::Encode {
                format: "video",
                message: "the encoder thread stopped".into(),
            }),
        }
    }

    fn join(&mut self) -> Result<VideoStats, RenderError> {
        self.tx.take();
        match self.handle.take() {
            Some(h) => h.join().unwrap_or_else(|_| {
                Err(RenderError::Encode {
                    format: "video",
                    message: "the encoder thread panicked".into(),
                })
            }),
            None => Err(RenderError::Encode {
                format: "video",
                message: "already finished".into(),
            }),
        }
    }
}

impl VideoWriter for BackgroundWriter {
    fn push(&mut self, frame: &RgbaImage) -> Result<(), RenderError> {
        let sent = self.tx.as_ref().map(|tx| tx.send(frame.clone()));
        match sent {
            Some(Ok(())) => Ok(()),
            // The encoder thread ended early: report its error.
            _ => Err(self.join().err().unwrap_or(RenderError::Encode {
                format: "video",
                message: "the encoder thread stopped".into(),
            })),
        }
    }

    fn finish(mut self: Box<Self>) -> Result<VideoStats, RenderError> {
        self.join()
    }
}

impl Drop for BackgroundWriter {
    fn drop(&mut self) {
        if self.handle.is_some() {
            let _ = self.join();
        }
    }
}
