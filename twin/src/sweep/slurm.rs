//! Past one machine: the sweep as a Slurm job array. `N` array tasks each run one shard
//! (`sweep PLAN --shard K/N -o DIR/shard-K`, resumable if requeued), and a merge job that
//! depends on all of them (`afterok`) joins the shards into `DIR`.

use std::path::{Path, PathBuf};

use crate::error::TwinError;

/// What the scripts run.
#[derive(Debug, Clone)]
pub struct SlurmJob {
    /// The `beamtwin` executable (absolute: the nodes run it from the shared file system).
    pub exe: PathBuf,
    /// The plan (absolute).
    pub plan: PathBuf,
    /// The rig file given with `--beam`, if any (absolute).
    pub beam: Option<PathBuf>,
    /// The output folder (absolute; the shards go in `shard-K` under it).
    pub out: PathBuf,
    /// Array tasks (shards).
    pub array: usize,
    /// Cores per task (`--cpus-per-task`; the task's `--jobs`).
    pub cpus_per_task: usize,
    /// Partition (`None`: the cluster's default).
    pub partition: Option<String>,
    /// Wall-time limit per task (`--time`, e.g. `01:00:00`).
    pub time_limit: Option<String>,
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

impl SlurmJob {
    /// Refuse what would break the scripts: a partition or time limit that is not one Slurm
    /// word (a newline would inject a line), an output path that `#SBATCH` cannot hold (a
    /// double quote, `%`, a newline).
    pub fn check(&self) -> Result<(), TwinError> {
        let word = |name: &'static str, v: &Option<String>| -> Result<(), TwinError> {
            match v {
                Some(s)
                    if s.is_empty()
                        || !s
                            .chars()
                            .all(|c| c.is_ascii_alphanumeric() || "_-:.,+".contains(c)) =>
                {
                    Err(TwinError::Argument {
                        name,
                        message: format!("`{s}`: one Slurm word (letters, digits, _ - : . , +)"),
                    })
                }
                _ => Ok(()),
            }
        };
        word("partition", &self.partition)?;
        word("time", &self.time_limit)?;
        let out = self.out.display().to_string();
        if out.contains(['"', '%', '\n', '\r']) {
            return Err(TwinError::Argument {
                name: "output",
                message: format!(
                    "{out}: an #SBATCH --output path cannot hold a double quote, % or a newline"
                ),
            });
        }
        if self.cpus_per_task == 0 {
            return Err(TwinError::Argument {
                name: "cpus_per_task",
                message: "must be ≥ 1".into(),
            });
        }
        Ok(())
    }

    fn header(&self, name: &str) -> String {
        let mut s = format!("#!/bin/bash\n#SBATCH --job-name={name}\n");
        if let Some(p) = &self.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        if let Some(t) = &self.time_limit {
            s += &format!("#SBATCH --time={t}\n");
        }
        s
    }

    /// The array script: task K runs shard K of N.
    pub fn array_script(&self) -> String {
        let beam = self
            .beam
            .as_ref()
            .map_or(String::new(), |b| format!(" --beam {}", quote(b)));
        format!(
            "{}#SBATCH --array=1-{n}\n#SBATCH --cpus-per-task={c}\n#SBATCH --output=\"{log}/shard-%a.log\"\nset -euo pipefail\nexec {exe} sweep {plan}{beam} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --jobs {c} --quiet -o {out}/shard-\"$SLURM_ARRAY_TASK_ID\"\n",
            self.header("beamtwin-sweep"),
            n = self.array,
            c = self.cpus_per_task,
            log = self.out.display(),
            exe = quote(&self.exe),
            plan = quote(&self.plan),
            out = quote(&self.out),
        )
    }

    /// The merge script (submitted with a dependency on the array).
    pub fn merge_script(&self) -> String {
        let shards: Vec<String> = (1..=self.array)
            .map(|k| quote(&self.out.join(format!("shard-{k}"))))
            .collect();
        format!(
            "{}#SBATCH --output=\"{log}/merge.log\"\nset -euo pipefail\nexec {exe} sweep merge {} -o {out}\n",
            self.header("beamtwin-merge"),
            shards.join(" "),
            log = self.out.display(),
            exe = quote(&self.exe),
            out = quote(&self.out),
        )
    }

    /// Write `sweep.sbatch` and `merge.sbatch` into the output folder; their paths.
    pub fn write(&self) -> Result<(PathBuf, PathBuf), TwinError> {
        self.check()?;
        std::fs::create_dir_all(&self.out).map_err(|e| TwinError::Io {
            path: self.out.display().to_string(),
            source: e,
        })?;
        let a = self.out.join("sweep.sbatch");
        let m = self.out.join("merge.sbatch");
        for (p, text) in [(&a, self.array_script()), (&m, self.merge_script())] {
            std::fs::write(p, text).map_err(|e| TwinError::Io {
                path: p.display().to_string(),
                source: e,
            })?;
        }
        Ok((a, m))
    }
}

/// Submit the array, then the merge with `--dependency=afterok:<array job>`; the two job ids.
pub fn submit(array_script: &Path, merge_script: &Path) -> Result<(String, String), TwinError> {
    let sbatch = |args: &[&str]| -> Result<String, TwinError> {
        let out = std::process::Command::new("sbatch")
            .args(args)
            .output()
            .map_err(|e| TwinError::Io {
                path: "sbatch".into(),
                source: e,
            })?;
        if !out.status.success() {
            return Err(TwinError::Argument {
                name: "submit",
                message: format!(
                    "sbatch {} failed: {}",
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
            });
        }
        // --parsable prints "jobid[;cluster]".
        let text = String::from_utf8_lossy(&out.stdout);
        Ok(text
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string())
    };
    let a = array_script.display().to_string();
    let m = merge_script.display().to_string();
    let array = sbatch(&["--parsable", &a])?;
    let merge = sbatch(&["--parsable", &format!("--dependency=afterok:{array}"), &m])?;
    Ok((array, merge))
}
