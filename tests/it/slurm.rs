//! A real single-node Slurm cluster on this machine runs a sharded sweep. The test writes a munge
//! key and a `slurm.conf` for this host (its own ports, state, spool, pid and log files in a
//! scratch folder), starts `munged`, `slurmctld` and `slurmd` in the foreground, submits the job
//! array and the merge job that `shoal sweep --slurm` writes (4 shards), waits for the merge, and
//! checks that the merged `sweep.json` is byte for byte the one of the same sweep run here. It
//! stops the daemons by their process ids. It needs root (slurmd starts the jobs) and Debian's
//! `slurm-wlm` and `munge` (`.ci/setup` installs them); when the daemons cannot start it fails and
//! says why.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::shoal;
use crate::sweep::small_sweep_args;

/// The longest the test waits for anything before it gives up (a hang guard, not a timing
/// check: the whole submission takes well under a minute here).
const PATIENCE: Duration = Duration::from_secs(600);

/// A binary of the Slurm or munge packages: on the PATH, or in the sbin folders (not always on
/// a test's PATH).
fn tool(name: &str) -> PathBuf {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/bin"].map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!(
                "`{name}` is not installed: the Slurm test needs Debian's slurm-wlm and munge \
                 (apt-get install slurm-wlm munge; .ci/setup installs them)"
            )
        })
}

fn tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let from = lines.len().saturating_sub(25);
    format!("--- {} ---\n{}", path.display(), lines[from..].join("\n"))
}

/// A daemon started by the test, in the foreground, so its pid is the child's.
struct Daemon {
    name: &'static str,
    child: Child,
    log: PathBuf,
}

/// The daemons of the scratch cluster; dropping it stops them (SIGTERM, then SIGKILL).
struct Cluster {
    scratch: tempfile::TempDir,
    conf: PathBuf,
    daemons: Vec<Daemon>,
}

impl Cluster {
    fn logs(&self) -> String {
        let mut out: Vec<String> = self.daemons.iter().map(|d| tail(&d.log)).collect();
        out.push(tail(&self.scratch.path().join("log/slurmctld.log")));
        out.push(tail(&self.scratch.path().join("log/slurmd.log")));
        out.join("\n")
    }

    fn fail(&self, why: &str) -> ! {
        panic!("{why}\n{}", self.logs())
    }

    /// Start `program args` in the foreground, its output into `log/<name>.out`.
    fn start(&mut self, name: &'static str, program: &Path, args: &[&str]) {
        let log = self.scratch.path().join("log").join(format!("{name}.out"));
        let out = std::fs::File::create(&log).unwrap();
        let err = out.try_clone().unwrap();
        let child = Command::new(program)
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| self.fail(&format!("cannot start {}: {e}", program.display())));
        self.daemons.push(Daemon { name, child, log });
    }

    /// Fail if a daemon has exited.
    fn all_running(&mut self) {
        let exited = self
            .daemons
            .iter_mut()
            .find_map(|d| match d.child.try_wait() {
                Ok(Some(status)) => Some((d.name, status)),
                _ => None,
            });
        if let Some((name, status)) = exited {
            self.fail(&format!("{name} exited ({status}) instead of running"));
        }
    }

    /// A Slurm client with this cluster's configuration.
    fn client(&self, name: &str) -> Command {
        let mut c = Command::new(tool(name));
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Stop every daemon by its pid, the last started first; true when each one exited.
    fn stop(&mut self) -> Vec<String> {
        let mut problems = Vec::new();
        while let Some(mut d) = self.daemons.pop() {
            let pid = d.child.id().to_string();
            let _ = Command::new("kill").args(["-TERM", &pid]).status();
            let until = Instant::now() + Duration::from_secs(20);
            loop {
                match d.child.try_wait() {
                    Ok(Some(_)) => break,
                    _ if Instant::now() > until => {
                        problems.push(format!("{} (pid {pid}) ignored SIGTERM: killed", d.name));
                        let _ = d.child.kill();
                        let _ = d.child.wait();
                        break;
                    }
                    _ => std::thread::sleep(Duration::from_millis(100)),
                }
            }
        }
        problems
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.stop();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap()
}

fn short_hostname() -> String {
    let out = Command::new("hostname").arg("-s").output();
    match out {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).trim().to_string(),
        _ => std::fs::read_to_string("/proc/sys/kernel/hostname")
            .unwrap_or_default()
            .trim()
            .split('.')
            .next()
            .unwrap_or_default()
            .to_string(),
    }
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("Uid:"))
        .and_then(|l| l.split_whitespace().nth(1).map(|u| u == "0"))
        .unwrap_or(false)
}

#[cfg(unix)]
fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// Start munged, slurmctld and slurmd on this host and wait until its node is idle.
fn start_cluster() -> Cluster {
    assert!(
        is_root(),
        "the Slurm test needs root: slurmd starts the jobs as their users (CI runs as root)"
    );
    let scratch = tempfile::Builder::new()
        .prefix("shoal-slurm-")
        .tempdir_in("/tmp")
        .unwrap();
    let s = scratch.path();
    for d in ["munge", "state", "spool", "log", "run"] {
        std::fs::create_dir_all(s.join(d)).unwrap();
    }
    set_mode(s, 0o755);
    set_mode(&s.join("munge"), 0o755);
    let key = s.join("munge/munge.key");
    let mut bytes = vec![0u8; 1024];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .unwrap();
    std::fs::write(&key, &bytes).unwrap();
    set_mode(&key, 0o400);
    let socket = s.join("munge/munge.socket");
    let host = short_hostname();
    assert!(!host.is_empty(), "cannot tell this host's name");
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (ctld_port, d_port) = (free_port(), free_port());
    let p = |rel: &str| s.join(rel).display().to_string();
    let conf_text = format!(
        "ClusterName=shoaltest\n\
         SlurmctldHost={host}(127.0.0.1)\n\
         SlurmctldPort={ctld_port}\n\
         SlurmdPort={d_port}\n\
         SlurmUser=root\n\
         SlurmdUser=root\n\
         AuthType=auth/munge\n\
         AuthInfo=socket={socket}\n\
         CredType=cred/munge\n\
         ProctrackType=proctrack/linuxproc\n\
         TaskPlugin=task/none\n\
         SelectType=select/cons_tres\n\
         SelectTypeParameters=CR_Core\n\
         AccountingStorageType=accounting_storage/none\n\
         JobCompType=jobcomp/none\n\
         JobAcctGatherType=jobacct_gather/none\n\
         MpiDefault=none\n\
         ReturnToService=2\n\
         DependencyParameters=kill_invalid_depend\n\
         StateSaveLocation={state}\n\
         SlurmdSpoolDir={spool}\n\
         SlurmctldPidFile={run}/slurmctld.pid\n\
         SlurmdPidFile={run}/slurmd.pid\n\
         SlurmctldLogFile={log}/slurmctld.log\n\
         SlurmdLogFile={log}/slurmd.log\n\
         NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
         PartitionName=shoal Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
        socket = socket.display(),
        state = p("state"),
        spool = p("spool"),
        run = p("run"),
        log = p("log"),
    );
    let conf = s.join("slurm.conf");
    std::fs::write(&conf, conf_text).unwrap();
    let mut cluster = Cluster {
        scratch,
        conf,
        daemons: Vec::new(),
    };
    let arg = |k: &str, v: &Path| format!("--{k}={}", v.display());
    let munge_args = [
        "-F".to_string(),
        "--force".to_string(),
        arg("key-file", &key),
        arg("socket", &socket),
        arg("pid-file", &cluster.scratch.path().join("run/munged.pid")),
        arg("log-file", &cluster.scratch.path().join("log/munged.log")),
        arg(
            "seed-file",
            &cluster.scratch.path().join("munge/munged.seed"),
        ),
    ];
    let munge_args: Vec<&str> = munge_args.iter().map(String::as_str).collect();
    cluster.start("munged", &tool("munged"), &munge_args);
    let until = Instant::now() + Duration::from_secs(30);
    while !socket.exists() {
        cluster.all_running();
        if Instant::now() > until {
            cluster.fail("munged did not create its socket");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let conf_arg = cluster.conf.display().to_string();
    cluster.start("slurmctld", &tool("slurmctld"), &["-D", "-f", &conf_arg]);
    cluster.start("slurmd", &tool("slurmd"), &["-D", "-f", &conf_arg]);
    let until = Instant::now() + PATIENCE;
    loop {
        cluster.all_running();
        let state = cluster
            .client("sinfo")
            .args(["-h", "-o", "%T"])
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default();
        if state == "idle" {
            break;
        }
        if Instant::now() > until {
            cluster.fail(&format!("the node did not become idle (sinfo: `{state}`)"));
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    cluster
}

#[test]
fn a_sweep_sharded_over_a_real_slurm_job_array_equals_the_local_sweep() {
    let mut cluster = start_cluster();
    let started = Instant::now();
    let work = cluster.scratch.path().join("work");
    std::fs::create_dir_all(&work).unwrap();
    let (out, scripts) = (work.join("sweep"), work.join("slurm"));
    let args = small_sweep_args();
    let written = shoal()
        .current_dir(&work)
        .arg("sweep")
        .args(&args)
        .arg("--out")
        .arg(&out)
        .arg("--slurm")
        .arg(&scripts)
        .args([
            "--shards",
            "4",
            "--cpus-per-task",
            "1",
            "--time",
            "00:20:00",
        ])
        .output()
        .unwrap();
    assert!(
        written.status.success(),
        "{}",
        String::from_utf8_lossy(&written.stderr)
    );

    // Submit the array and the merge job after it, and wait for the merge.
    let mut submit = cluster
        .client("sh")
        .arg(scripts.join("submit.sh"))
        .arg("--wait")
        .env("SHOAL", env!("CARGO_BIN_EXE_shoal"))
        .env(
            "PATH",
            format!(
                "/usr/bin:/bin:/usr/sbin:/sbin:{}",
                std::env::var("PATH").unwrap_or_default()
            ),
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let until = Instant::now() + PATIENCE;
    let status = loop {
        cluster.all_running();
        if let Some(status) = submit.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > until {
            let _ = submit.kill();
            let _ = cluster.client("scancel").args(["--user", "root"]).status();
            let queue = cluster
                .client("squeue")
                .output()
                .map(|o| o.stdout)
                .unwrap_or_default();
            cluster.fail(&format!(
                "the jobs did not end in {PATIENCE:?}; squeue:\n{}",
                String::from_utf8_lossy(&queue)
            ));
        }
        std::thread::sleep(Duration::from_millis(250));
    };
    let slurm_s = started.elapsed().as_secs_f64();
    let mut said = String::new();
    let _ = submit
        .stdout
        .take()
        .map(|mut o| o.read_to_string(&mut said));
    let _ = submit
        .stderr
        .take()
        .map(|mut o| o.read_to_string(&mut said));
    let job_logs: Vec<String> = (0..4)
        .map(|i| tail(&scripts.join(format!("logs/shard-{i}.out"))))
        .chain([tail(&scripts.join("logs/merge.out"))])
        .collect();
    if !status.success() {
        cluster.fail(&format!(
            "submit.sh --wait: {status}\n{said}\n{}",
            job_logs.join("\n")
        ));
    }

    // Each task ran its own shard: the cases with index % 4 == task.
    for i in 0..4u64 {
        let dir = out.join(format!("shards/{i}"));
        let plan = shoal::sweep::read_plan_file(&dir).unwrap();
        assert_eq!(plan.shard, Some(shoal::check::Shard { index: i, count: 4 }));
        let cases = shoal::sweep::read_cases(&dir).unwrap();
        assert_eq!(cases.len(), 3, "shard {i}");
        assert!(cases.iter().all(|c| c.index % 4 == i), "shard {i}");
    }
    let merged = std::fs::read_to_string(out.join("sweep.json")).unwrap_or_else(|e| {
        cluster.fail(&format!(
            "no merged sweep.json ({e})\n{said}\n{}",
            job_logs.join("\n")
        ))
    });

    // The same sweep here, unsharded.
    let local = work.join("local");
    let run = shoal()
        .current_dir(&work)
        .arg("sweep")
        .args(&args)
        .arg("--out")
        .arg(&local)
        .args(["--jobs", "2", "--no-plots"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let here = std::fs::read_to_string(local.join("sweep.json")).unwrap();
    assert!(
        merged == here,
        "the merged sweep.json differs from the local one"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.csv")).unwrap(),
        std::fs::read_to_string(local.join("sweep.csv")).unwrap()
    );
    assert!(
        out.join("report.html").is_file(),
        "the merge job writes the report"
    );
    let problems = cluster.stop();
    assert!(problems.is_empty(), "{problems:?}");
    eprintln!(
        "slurm: 4-task array + merge of 12 cases in {slurm_s:.1} s (from sbatch to the merged report)"
    );
}
