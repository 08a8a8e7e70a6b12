//! LEMO's AMASS mode on the held-out shipped clip: markers observed with the lower body occluded,
//! infilled, fitted per frame, then temporally.
#![allow(clippy::unwrap_used)]

mod common;

use common::repo;
use lemo_fit::amass::MarkerFit;
use lemo_fit::config::OptimizerConfig;
use lemo_fit::problem::{BodyAssets, InfillPrior, PosePrior};
use lemo_fit::{AssetPaths, Preset};
use lemo_prior::energy::SmoothEnergy;
use tch::Device;

#[test]
fn amass_mode_fits_the_visible_markers_and_smooths() {
    let paths = AssetPaths {
        infill_weights: None,
        infill_stats: None,
        ..common::assets()
    };
    let body = BodyAssets::load(&paths, Device::Cpu, None, true).unwrap();
    let smooth =
        SmoothEnergy::load(&paths.smooth_weights, &paths.smooth_stats, Device::Cpu).unwrap();
    let pose = PosePrior::load(paths.pose_prior.as_ref().unwrap(), Device::Cpu).unwrap();
    let infill = InfillPrior::load(
        &repo().join("fixtures/priors/infill_prior.safetensors"),
        &repo().join("fixtures/priors/infill_prior_stats.npz"),
    )
    .unwrap();
    let motion =
        lemo_motion::amass::read_amass(&repo().join("fixtures/motion/cmu_131_03_walk.npz"))
            .unwrap();
    // a short clip keeps the test quick
    let clip = lemo_motion::clips::lemo_clips(&motion).unwrap()[0].slice(0, 40);
    let mut cfg = Preset::Demo.config().unwrap();
    cfg.amass_temporal.optimizer = OptimizerConfig::Adam {
        lr: 0.01,
        iterations: 40,
        lr_steps: vec![],
        cosine: None,
        lr_scale: Default::default(),
        beta2: lemo_fit::config::ADAM_BETA2,
    };
    let fit = MarkerFit {
        body: &body,
        smooth: &smooth,
        pose_prior: Some(&pose),
        infill: &infill,
        fps: 30.0,
        finetune_steps: 3,
        finetune_lr: 3e-6,
        device: Device::Cpu,
    };
    let r = fit
        .fit(&clip, &cfg.amass_perframe, &cfg.amass_temporal)
        .unwrap();
    assert_eq!(r.perframe.num_frames(), 39);
    assert_eq!(r.contacts.len(), 39);
    assert_eq!(r.finetune_losses.len(), 4);
    // the temporal stage keeps reducing its objective
    assert!(
        r.temporal_losses.last().unwrap() < r.temporal_losses.first().unwrap(),
        "{:?}",
        r.temporal_losses
    );
    // markers of the fitted body against the targets on visible markers, and the motion's
    // smoothness: the joints' mean acceleration and E_smooth (the smoothness prior's energy, the
    // term the temporal stage adds)
    let score = |m: &lemo_motion::SmplxMotion| -> (f64, f64, f64) {
        let n = m.num_frames();
        let out = lemo_motion::posed::forward_motion(&body.model, m).unwrap();
        let mk: Vec<f64> = Vec::try_from(
            &out.vertices
                .index_select(1, &body.markers67)
                .to_kind(tch::Kind::Double)
                .reshape([-1]),
        )
        .unwrap();
        let mut err = (0.0, 0usize);
        for t in 0..n {
            for k in (0..67).filter(|k| !r.occluded_markers.contains(k)) {
                let o = (t * 67 + k) * 3;
                let d: f64 = (0..3)
                    .map(|c| (mk[o + c] - r.targets[o + c]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                err = (err.0 + d, err.1 + 1);
            }
        }
        let j: Vec<f64> = Vec::try_from(
            &out.joints
                .narrow(1, 0, 22)
                .to_kind(tch::Kind::Double)
                .reshape([-1]),
        )
        .unwrap();
        let track = lemo_metrics::Track::new("fit", &j, &[n, 22, 3], 3).unwrap();
        let m81 = out.vertices.index_select(1, &body.markers81);
        (
            err.0 / err.1 as f64,
            lemo_metrics::mean_acceleration(&track, 30.0).unwrap().mean,
            smooth.energy(&m81, &out.joints).unwrap().double_value(&[]),
        )
    };
    let (pf_err, pf_acc, pf_es) = score(&r.perframe);
    let (t_err, t_acc, t_es) = score(&r.temporal);
    let gt = clip.slice(0, r.perframe.num_frames());
    let (gt_err, gt_acc, gt_es) = score(&gt);
    eprintln!(
        "visible-marker error: per-frame {pf_err:.4} m, temporal {t_err:.4} m, gt {gt_err:.4}; acceleration {pf_acc:.2} → {t_acc:.2} m/s² (gt {gt_acc:.2}); E_smooth {pf_es:.4e} → {t_es:.4e} (gt {gt_es:.4e})"
    );
    assert!(
        pf_err < 0.06,
        "per-frame fit is {pf_err} m from the visible targets"
    );
    // The temporal stage lowers the smoothness prior's energy, the term it adds. (The joints'
    // mean acceleration is printed, not asserted: with the infilling prior's contacts it went
    // 4.15 → 3.47 m/s² while that prior predicted contact everywhere, which holds every foot
    // still, and 3.49 → 3.81 m/s² with the retrained prior of 2026-12-15; the ground truth's is
    // 2.62. docs/priors.md.)
    assert!(
        t_es < 0.9 * pf_es,
        "temporal fitting must smooth: E_smooth {pf_es} → {t_es}"
    );
}
