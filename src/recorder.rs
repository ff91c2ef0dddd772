//! The run record as a live run makes it: every closed horizon and every trajectory sample is
//! appended to `horizons.jsonl` and `samples.jsonl` in the record directory as it comes (one JSON
//! object a line), so a long run's memory stays flat; at the end they are read back once into
//! `run.json` and the figures. Without a directory nothing is kept unless asked
//! (`keep_in_memory`, for callers that want the record returned, e.g. tests). Not the format:
//! that is [`crate::record`].

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::record::{HorizonRecord, RunRecord, Sample};

/// Where the record goes while a run flies.
pub struct Recorder {
    dir: Option<PathBuf>,
    horizons_out: Option<BufWriter<File>>,
    samples_out: Option<BufWriter<File>>,
    keep: bool,
    horizons: Vec<HorizonRecord>,
    samples: Vec<Sample>,
}

const HORIZONS: &str = "horizons.jsonl";
const SAMPLES: &str = "samples.jsonl";

fn create(dir: &Path, name: &str) -> std::io::Result<BufWriter<File>> {
    Ok(BufWriter::new(File::create(dir.join(name))?))
}

fn append<T: serde::Serialize>(out: &mut BufWriter<File>, item: &T) -> std::io::Result<()> {
    serde_json::to_writer(&mut *out, item).map_err(std::io::Error::other)?;
    out.write_all(b"\n")
}

fn read_back<T: serde::de::DeserializeOwned>(path: &Path) -> std::io::Result<Vec<T>> {
    let mut items = Vec::new();
    for (n, line) in BufReader::new(File::open(path)?).lines().enumerate() {
        let item = serde_json::from_str(&line?).map_err(|e| {
            std::io::Error::other(format!("{} line {}: {e}", path.display(), n + 1))
        })?;
        items.push(item);
    }
    Ok(items)
}

impl Recorder {
    /// Stream into `dir` (created if missing) if given; keep in memory too if `keep`.
    pub fn new(dir: Option<&Path>, keep: bool) -> std::io::Result<Self> {
        let (h, s) = match dir {
            Some(d) => {
                std::fs::create_dir_all(d)?;
                (Some(create(d, HORIZONS)?), Some(create(d, SAMPLES)?))
            }
            None => (None, None),
        };
        Ok(Self {
            dir: dir.map(Path::to_path_buf),
            horizons_out: h,
            samples_out: s,
            keep,
            horizons: Vec::new(),
            samples: Vec::new(),
        })
    }

    /// Keeps nothing.
    pub fn discard() -> Self {
        Self {
            dir: None,
            horizons_out: None,
            samples_out: None,
            keep: false,
            horizons: Vec::new(),
            samples: Vec::new(),
        }
    }

    pub fn horizon(&mut self, h: &HorizonRecord) -> std::io::Result<()> {
        if self.keep {
            self.horizons.push(h.clone());
        }
        match self.horizons_out.as_mut() {
            Some(out) => append(out, h),
            None => Ok(()),
        }
    }

    pub fn sample(&mut self, s: Sample) -> std::io::Result<()> {
        let r = match self.samples_out.as_mut() {
            Some(out) => append(out, &s),
            None => Ok(()),
        };
        if self.keep {
            self.samples.push(s);
        }
        r
    }

    /// The whole record: `header` (its horizons and samples are replaced) with what was kept
    /// or, with a directory, what was streamed there, then also written as `run.json` with
    /// the figures.
    pub fn finish(mut self, mut header: RunRecord) -> std::io::Result<RunRecord> {
        let Some(dir) = self.dir.take() else {
            header.horizons = std::mem::take(&mut self.horizons);
            header.samples = std::mem::take(&mut self.samples);
            return Ok(header);
        };
        for out in [self.horizons_out.take(), self.samples_out.take()]
            .into_iter()
            .flatten()
        {
            out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        }
        header.horizons = read_back(&dir.join(HORIZONS))?;
        header.samples = read_back(&dir.join(SAMPLES))?;
        std::fs::write(
            dir.join("run.json"),
            serde_json::to_string_pretty(&header).map_err(std::io::Error::other)?,
        )?;
        crate::plot::write_figures(&header, &dir)?;
        Ok(header)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::State;

    fn header() -> RunRecord {
        RunRecord {
            names: vec!["a".into(), "b".into()],
            leader: 0,
            slots: vec![[0.0; 4]; 2],
            d_safe_m: 5.0,
            d_com_m: 50.0,
            horizon_s: 1.0,
            thrust_max_n: 6000.0,
            roll_max_rad: 1.0,
            horizons: Vec::new(),
            samples: Vec::new(),
            reached: false,
            horizons_to_reach: None,
            outcome: Default::default(),
            stopped: false,
            verdict: String::new(),
        }
    }

    #[test]
    fn streams_to_disk_and_reads_back_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("wingman-recorder-{}", std::process::id()));
        let mut r = Recorder::new(Some(&dir), false).expect("dir");
        let samples: Vec<Sample> = (0..50)
            .map(|i| Sample {
                t_s: 0.1 * i as f64,
                states: vec![
                    Some(State::new(
                        2.0,
                        1.0 / 3.0,
                        10.002390607029197 * i as f64,
                        -0.1,
                    )),
                    None,
                ],
            })
            .collect();
        for s in &samples {
            r.sample(s.clone()).expect("append");
        }
        let record = r.finish(header()).expect("finish");
        assert!(dir.join("run.json").is_file());
        assert_eq!(
            serde_json::to_string(&record.samples).expect("json"),
            serde_json::to_string(&samples).expect("json")
        );
        let _ = std::fs::remove_dir_all(&dir);
        // Without a directory only what is kept comes back.
        let mut r = Recorder::new(None, false).expect("no dir");
        r.sample(samples[0].clone()).expect("nothing to write");
        assert!(r.finish(header()).expect("finish").samples.is_empty());
    }
}
