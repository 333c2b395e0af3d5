//! Encoded files decode back: MP4 read by an independent demuxer (the `mp4` crate) and decoded
//! by openh264 to the right frame count, size and content; GIF and PNG frames likewise.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use render::prelude::*;

fn frames(n: usize, w: u32, h: u32) -> Vec<RgbaImage> {
    // Synthetic, codec-friendly content: a gradient with a moving dark block.
    (0..n)
        .map(|k| {
            let mut img = RgbaImage::filled(w, h, [0, 0, 0, 255]);
            for y in 0..h {
                for x in 0..w {
                    let i = ((y * w + x) * 4) as usize;
                    img.data[i] = (x * 255 / w) as u8;
                    img.data[i + 1] = (y * 255 / h) as u8;
                    img.data[i + 2] = 128;
                }
            }
            img.fill_rect(20 + 10 * k as i64, 60, 80, 80, [20, 20, 20, 255], 1.0);
            img
        })
        .collect()
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10()
}

#[test]
fn an_mp4_demuxes_and_decodes_to_the_frames_that_went_in() {
    let (w, h, n) = (640u32, 360u32, 24usize);
    let src = frames(n, w, h);
    let path = std::env::temp_dir().join(format!("render-{}.mp4", std::process::id()));
    let opt = VideoOptions {
        fps: 12.0,
        bitrate_bps: 3_000_000,
    };
    let mut wr = open_writer(&path, w, h, opt).unwrap();
    for f in &src {
        wr.push(f).unwrap();
    }
    let stats = wr.finish().unwrap();
    assert_eq!(stats.frames, n as u64);
    assert!((stats.duration_s - 2.0).abs() < 1e-9);

    let file = std::fs::File::open(&path).unwrap();
    let size = file.metadata().unwrap().len();
    let mut mp4 = mp4::Mp4Reader::read_header(std::io::BufReader::new(file), size).unwrap();
    let (id, track) = mp4
        .tracks()
        .iter()
        .find(|(_, t)| {
            t.media_type()
                .map(|m| m == mp4::MediaType::H264)
                .unwrap_or(false)
        })
        .map(|(id, t)| (*id, t))
        .expect("an H.264 track");
    assert_eq!((track.width() as u32, track.height() as u32), (w, h));
    assert_eq!(track.sample_count() as usize, n);
    let secs = track.duration().as_secs_f64();
    assert!((secs - 2.0).abs() < 0.1, "duration {secs}");
    let sps = track.sequence_parameter_set().unwrap().to_vec();
    let pps = track.picture_parameter_set().unwrap().to_vec();

    let mut dec = openh264::decoder::Decoder::new().unwrap();
    let start = [0u8, 0, 0, 1];
    let mut decoded = Vec::new();
    for s in 1..=n as u32 {
        let sample = mp4.read_sample(id, s).unwrap().unwrap();
        // AVCC (4-byte lengths) → Annex B; parameter sets before the first access unit.
        let mut au = Vec::new();
        if s == 1 {
            for ps in [&sps, &pps] {
                au.extend_from_slice(&start);
                au.extend_from_slice(ps);
            }
        }
        let b = &sample.bytes;
        let mut i = 0;
        while i + 4 <= b.len() {
            let len = u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
            au.extend_from_slice(&start);
            au.extend_from_slice(&b[i + 4..i + 4 + len]);
            i += 4 + len;
        }
        if let Some(yuv) = dec.decode(&au).unwrap() {
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            yuv.write_rgb8(&mut rgb);
            decoded.push(rgb);
        }
    }
    for yuv in dec.flush_remaining().unwrap() {
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        yuv.write_rgb8(&mut rgb);
        decoded.push(rgb);
    }
    assert_eq!(decoded.len(), n, "every sample decodes to a frame");
    // Content: frame 12 matches its source to PSNR > 30 dB (H.264 at 3 Mb/s, 640×360).
    let p = psnr(&decoded[12], &src[12].to_rgb());
    assert!(p > 30.0, "PSNR {p:.1} dB");
    // And it is that frame, not a neighbour: the moving block sits where frame 12 put it.
    assert!(psnr(&decoded[12], &src[20].to_rgb()) < p - 3.0);
    std::fs::remove_file(path).ok();
}

#[test]
fn gif_and_png_frames_decode_to_the_right_count_and_size() {
    let (w, h, n) = (160u32, 120u32, 5usize);
    let src = frames(n, w, h);
    let dir = std::env::temp_dir().join(format!("render-frames-{}", std::process::id()));
    let gif_path = dir.with_extension("gif");
    for path in [&gif_path, &dir] {
        let mut wr = open_writer(path, w, h, VideoOptions::default()).unwrap();
        for f in &src {
            wr.push(f).unwrap();
        }
        wr.finish().unwrap();
    }
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts
        .read_info(std::fs::File::open(&gif_path).unwrap())
        .unwrap();
    let mut count = 0;
    while let Some(f) = d.read_next_frame().unwrap() {
        assert_eq!((f.width as u32, f.height as u32), (w, h));
        count += 1;
    }
    assert_eq!(count, n);
    let back = RgbaImage::read_png(&dir.join("frame_00003.png")).unwrap();
    assert_eq!(back, src[3], "PNG is lossless");
    assert!(open_writer(&dir.with_extension("avi"), w, h, VideoOptions::default()).is_err());
    let odd = open_writer(
        &dir.with_extension("mp4"),
        161,
        120,
        VideoOptions::default(),
    );
    assert!(odd.err().unwrap().to_string().contains("even"));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_file(gif_path).ok();
}
