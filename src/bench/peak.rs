//! The device's peak floating-point rate: the denominator of `idx bench train-step`'s efficiency.
//!
//! GPUs: dense TF32 tensor-core peaks from NVIDIA's data sheets, since jax's default precision
//! runs float32 matmuls as TF32 there. CPUs: every core's vector FMA units, full each cycle.

/// A peak rate and how it was reached, for the printed line.
#[derive(Debug, PartialEq)]
pub struct Peak {
    pub gflops: f64,
    pub basis: String,
}

/// Dense peaks in TFLOP/s, as (PJRT device-kind text, TF32, BF16), most specific name first.
/// docs/benchmarks.md prints the same table.
pub const GPU_PEAKS: &[(&str, f64, f64)] = &[
    ("H200", 494.7, 989.4),
    ("H100 PCIe", 378.0, 756.0),
    ("H100", 494.7, 989.4),
    ("A100", 156.0, 312.0),
    ("L40S", 183.0, 362.1),
    ("L4", 60.0, 121.0),
    ("A10", 62.5, 125.0),
    ("RTX 4090", 82.6, 165.2),
];

/// The peak of a GPU by the device kind PJRT reports ("NVIDIA H100 80GB HBM3"), if it is listed.
pub fn gpu_peak(device_kind: &str) -> Option<Peak> {
    GPU_PEAKS
        .iter()
        .find(|(name, ..)| device_kind.contains(name))
        .map(|(name, tf32, _)| Peak {
            gflops: tf32 * 1e3,
            basis: format!("{device_kind}: {name} dense TF32 {tf32} TFLOP/s"),
        })
}

/// Vector FMA units per core assumed for x86 (two on every server core since Haswell and Zen 2).
const FMA_UNITS: f64 = 2.0;

/// The CPU's float32 FMA peak: cores × lanes × FMA units × 2 FLOPs × clock, from the given
/// `/proc/cpuinfo` text and the maximum clock in kHz where the kernel reports one.
pub fn cpu_peak(cores: usize, cpuinfo: &str, max_khz: Option<f64>) -> Option<Peak> {
    let field = |key: &str| {
        cpuinfo
            .lines()
            .find(|line| line.split(':').next().map(str::trim) == Some(key))
            .and_then(|line| line.split_once(':'))
            .map(|(_, value)| value.trim().to_string())
    };
    let flags = field("flags")
        .or_else(|| field("Features"))
        .unwrap_or_default();
    let has = |flag: &str| flags.split_whitespace().any(|f| f == flag);
    let (lanes, isa) = if has("avx512f") {
        (16.0, "AVX-512")
    } else if has("avx2") && has("fma") {
        (8.0, "AVX2+FMA")
    } else if has("asimd") {
        (4.0, "NEON")
    } else {
        return None;
    };
    let ghz = match max_khz {
        Some(khz) => khz / 1e6,
        None => field("cpu MHz")?.parse::<f64>().ok()? / 1e3,
    };
    let gflops = cores as f64 * lanes * FMA_UNITS * 2.0 * ghz;
    let model = field("model name").unwrap_or_else(|| "CPU".into());
    Some(Peak {
        gflops,
        basis: format!(
            "{model}: {cores} cores × {lanes} float32 lanes ({isa}) × {FMA_UNITS} FMA units × 2 \
             × {ghz:.2} GHz"
        ),
    })
}

/// The host CPU's peak, from `/proc/cpuinfo` and cpufreq's maximum clock.
pub fn this_cpu_peak() -> Option<Peak> {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let max_khz = std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq")
        .ok()
        .and_then(|text| text.trim().parse::<f64>().ok());
    let cores = std::thread::available_parallelism().ok()?.get();
    cpu_peak(cores, &cpuinfo, max_khz)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpus_match_their_most_specific_entry() {
        assert_eq!(gpu_peak("NVIDIA H100 80GB HBM3").unwrap().gflops, 494_700.0);
        assert_eq!(gpu_peak("NVIDIA H100 PCIe").unwrap().gflops, 378_000.0);
        assert_eq!(gpu_peak("NVIDIA A100-SXM4-80GB").unwrap().gflops, 156_000.0);
        assert_eq!(gpu_peak("NVIDIA A10").unwrap().gflops, 62_500.0);
        assert!(gpu_peak("Tesla K80").is_none());
    }

    #[test]
    fn the_cpu_peak_counts_lanes_units_and_clock() {
        let cpuinfo =
            "model name\t: AMD EPYC\ncpu MHz\t\t: 2000.000\nflags\t\t: fpu sse avx avx2 fma\n";
        let peak = cpu_peak(2, cpuinfo, None).unwrap();
        assert_eq!(peak.gflops, 2.0 * 8.0 * 2.0 * 2.0 * 2.0);
        assert!(
            peak.basis.starts_with("AMD EPYC: 2 cores"),
            "{}",
            peak.basis
        );
        // cpufreq's maximum clock wins over the momentary "cpu MHz".
        assert_eq!(
            cpu_peak(1, cpuinfo, Some(3_000_000.0)).unwrap().gflops,
            96.0
        );
        let avx512 = cpuinfo.replace("fma", "fma avx512f");
        assert_eq!(cpu_peak(1, &avx512, None).unwrap().gflops, 128.0);
        assert!(cpu_peak(2, "flags\t: fpu sse\n", None).is_none());
    }
}
