//! `shoal sweep --slurm DIR`: the Slurm batch scripts of a sharded sweep. `sweep.sbatch` is a
//! job array of N tasks, task I running `shoal sweep ... --shard I/N --out OUT/shards/I
//! --resume` (so a requeued task goes on where it stopped); `merge.sbatch` runs `shoal merge` of
//! the N shard folders into OUT; `submit.sh` submits the array, then the merge job with
//! `--dependency=afterok:<array>` (it starts when every task has ended with status 0).

use std::path::{Path, PathBuf};

use super::{SweepError, SweepSpec};
use crate::output;

/// What the scripts ask Slurm for, and where they put things.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmOptions {
    /// The folder the scripts are written to (with `logs/` for the jobs' output).
    pub dir: PathBuf,
    /// Tasks in the array (shards).
    pub shards: u64,
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// `--time` of each task and of the merge job (`HH:MM:SS`, `D-HH`, …), if any.
    pub time: Option<String>,
    /// `--cpus-per-task`: each task's `--jobs`.
    pub cpus_per_task: u32,
    /// More `#SBATCH` options for every job (`--account=lab`, `--mem=4G`, `--qos=short`).
    pub sbatch_args: Vec<String>,
    /// `--keep` for the shards (every case's run folder).
    pub keep: bool,
}

/// The files [`write_scripts`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmScripts {
    /// The job array.
    pub array: PathBuf,
    /// The merge job.
    pub merge: PathBuf,
    /// Submits both.
    pub submit: PathBuf,
}

/// `s` quoted for a POSIX shell when it needs it.
pub fn sh_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_./=:,+-@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

fn absolute(p: &Path, cwd: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        cwd.join(p)
    }
}

/// The `#SBATCH` lines every job shares.
fn common_header(o: &SlurmOptions, cwd: &Path, cpus: u32) -> String {
    let mut h = format!(
        "#SBATCH --chdir={}\n#SBATCH --cpus-per-task={cpus}\n",
        sh_quote(&cwd.display().to_string())
    );
    if let Some(p) = &o.partition {
        h.push_str(&format!("#SBATCH --partition={}\n", sh_quote(p)));
    }
    if let Some(t) = &o.time {
        h.push_str(&format!("#SBATCH --time={}\n", sh_quote(t)));
    }
    for a in &o.sbatch_args {
        h.push_str(&format!("#SBATCH {a}\n"));
    }
    h
}

/// Write `sweep.sbatch`, `merge.sbatch` and `submit.sh` into `options.dir` for the sweep `spec`
/// into `out`. `shoal` is the binary the jobs run (the environment variable `SHOAL` overrides it
/// at submission); `cwd` the folder they run in (relative paths of `spec` and `out` are taken
/// from there).
pub fn write_scripts(
    spec: &SweepSpec,
    out: &Path,
    options: &SlurmOptions,
    shoal: &Path,
    cwd: &Path,
) -> Result<SlurmScripts, SweepError> {
    if options.shards == 0 {
        return Err(SweepError::BadInput(
            "--shards must be at least 1".to_string(),
        ));
    }
    let dir = absolute(&options.dir, cwd);
    let logs = dir.join("logs");
    output::create_dir(&logs)?;
    let n = options.shards;
    let q = |p: &Path| sh_quote(&p.display().to_string());
    let shoal_line = format!("SHOAL=${{SHOAL:-{}}}\n", q(shoal));
    let out_q = q(out);
    let sweep_args: Vec<String> = spec.args().iter().map(|a| sh_quote(a)).collect();

    let mut array = format!(
        "#!/bin/bash\n\
         # A sharded `shoal sweep`, written by `shoal sweep --slurm`: task I of this array runs\n\
         # shard I/{n} into {out}/shards/I (resuming what a requeued task left);\n\
         # merge.sbatch combines them. Submit both with submit.sh.\n\
         #SBATCH --job-name=shoal-sweep\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --output={log}\n",
        out = out.display(),
        last = n - 1,
        log = q(&logs.join("shard-%a.out")),
    );
    array.push_str(&common_header(options, cwd, options.cpus_per_task));
    array.push_str("set -euo pipefail\n");
    array.push_str(&shoal_line);
    array.push_str(&format!(
        "exec \"$SHOAL\" sweep {} --jobs \"${{SLURM_CPUS_PER_TASK:-{cpus}}}\" \
         --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --out {out_q}/shards/\"$SLURM_ARRAY_TASK_ID\" \
         --resume --no-plots{keep}\n",
        sweep_args.join(" "),
        cpus = options.cpus_per_task,
        keep = if options.keep { " --keep" } else { "" },
    ));

    let shard_dirs: Vec<String> = (0..n).map(|i| format!("{out_q}/shards/{i}")).collect();
    let mut merge = format!(
        "#!/bin/bash\n\
         # Merges the {n} shards of a `shoal sweep` (sweep.sbatch) into {out}.\n\
         #SBATCH --job-name=shoal-merge\n\
         #SBATCH --output={log}\n",
        out = out.display(),
        log = q(&logs.join("merge.out")),
    );
    merge.push_str(&common_header(options, cwd, 1));
    merge.push_str("set -euo pipefail\n");
    merge.push_str(&shoal_line);
    merge.push_str(&format!(
        "exec \"$SHOAL\" merge {} --out {out_q}\n",
        shard_dirs.join(" ")
    ));

    let submit = "#!/bin/sh\n\
         # Submits the shards (a job array) and the merge job, which starts once every shard has\n\
         # ended with status 0 (afterok). Arguments go to the merge job's sbatch: with `--wait`\n\
         # it waits for the merge and exits 0 only if the merge job completed (sbatch --wait\n\
         # alone says 0 for a job cancelled because a shard failed).\n\
         set -eu\n\
         cd \"$(dirname \"$0\")\"\n\
         array=$(sbatch --parsable sweep.sbatch)\n\
         array=${array%%;*}\n\
         echo \"shards: job array $array\"\n\
         status=0\n\
         merge=$(sbatch --parsable --dependency=afterok:\"$array\" \"$@\" merge.sbatch) || status=$?\n\
         merge=${merge%%;*}\n\
         [ -n \"$merge\" ] || exit 1\n\
         echo \"merge: job $merge\"\n\
         case \" $* \" in\n\
         *\" --wait \"* | *\" -W \"*)\n\
             state=$(scontrol show job \"$merge\" | sed -n 's/.*JobState=\\([A-Z_]*\\).*/\\1/p')\n\
             echo \"merge: $state\"\n\
             [ \"$state\" = COMPLETED ] ;;\n\
         *) exit \"$status\" ;;\n\
         esac\n";

    let files = SlurmScripts {
        array: dir.join("sweep.sbatch"),
        merge: dir.join("merge.sbatch"),
        submit: dir.join("submit.sh"),
    };
    output::write_atomic(&files.array, array.as_bytes())?;
    output::write_atomic(&files.merge, merge.as_bytes())?;
    output::write_atomic(&files.submit, submit.as_bytes())?;
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_quoting_keeps_plain_words_and_quotes_the_rest() {
        assert_eq!(sh_quote("scenarios/a.toml"), "scenarios/a.toml");
        assert_eq!(
            sh_quote("robots[0].start_m=[0,1,2]"),
            "'robots[0].start_m=[0,1,2]'"
        );
        assert_eq!(sh_quote("it's"), "'it'\\''s'");
        assert_eq!(sh_quote(""), "''");
    }

    #[test]
    fn scripts_run_each_shard_and_merge_after_ok() {
        let dir = tempfile::tempdir().unwrap();
        let spec = SweepSpec {
            files: vec!["scenarios/single_line.toml".into()],
            seeds: Some(vec![0, 1, 2, 3, 4, 5]),
            grid: vec!["duration_s=1,2".parse().unwrap()],
            set: vec!["controller.kind=pd".into()],
        };
        let options = SlurmOptions {
            dir: dir.path().join("slurm"),
            shards: 3,
            partition: Some("short".into()),
            time: Some("00:10:00".into()),
            cpus_per_task: 2,
            sbatch_args: vec!["--mem=1G".into()],
            keep: false,
        };
        let files = write_scripts(
            &spec,
            Path::new("out/sw"),
            &options,
            Path::new("/opt/shoal"),
            Path::new("/home/lab"),
        )
        .unwrap();
        let array = std::fs::read_to_string(&files.array).unwrap();
        for want in [
            "#SBATCH --array=0-2\n",
            "#SBATCH --partition=short\n",
            "#SBATCH --time=00:10:00\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --mem=1G\n",
            "#SBATCH --chdir=/home/lab\n",
            "SHOAL=${SHOAL:-/opt/shoal}\n",
            "sweep scenarios/single_line.toml --seeds 0..6 --grid duration_s=1,2 \
             --set controller.kind=pd --jobs \"${SLURM_CPUS_PER_TASK:-2}\" \
             --shard \"$SLURM_ARRAY_TASK_ID/3\" --out out/sw/shards/\"$SLURM_ARRAY_TASK_ID\" \
             --resume --no-plots\n",
        ] {
            assert!(array.contains(want), "{want} not in\n{array}");
        }
        let merge = std::fs::read_to_string(&files.merge).unwrap();
        assert!(
            merge.contains("merge out/sw/shards/0 out/sw/shards/1 out/sw/shards/2 --out out/sw\n"),
            "{merge}"
        );
        let submit = std::fs::read_to_string(&files.submit).unwrap();
        assert!(
            submit.contains("--dependency=afterok:\"$array\""),
            "{submit}"
        );
    }
}
