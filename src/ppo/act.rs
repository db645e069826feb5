//! A fast tanh for the CPU backends.
//!
//! burn's CPU backends evaluate `tanh` element by element through libm's scalar `tanhf`
//! (`expm1f` inside). In a 2×256 tanh actor-critic that was ~38 % of all training time on the
//! 2-core machine (perf: `__expm1f` 27 %, `__tanhf` 12 %), more than the matrix products. On
//! flex and ndarray [`tanh`] instead evaluates a rational approximation in one loop the
//! compiler vectorises, and keeps autodiff exact with a straight-through construction:
//! `y + (x − detach(x))·(1 − y²)` has the value `y` (the bracket is exactly zero) and the
//! derivative `1 − y²`, the same backward burn's own tanh uses. Other devices (cuda, wgpu) use
//! burn's tanh unchanged.

use burn::tensor::{Device, Tensor, TensorData, activation};

/// Beyond this |x| the f32 tanh rounds to ±1; the rational form is clamped there.
const CLAMP: f32 = 7.905_311;
/// From this |x| on, tanh(x) is ±1 to f32 precision (1 − tanh(9) = 3·10⁻⁸).
const SATURATE: f32 = 9.0;
/// Below this |x|, tanh(x) = x to f32 precision.
const TINY: f32 = 4e-4;

/// tanh(x) for one f32: a [13/6] odd rational approximation on [−7.9053, 7.9053] (the form used
/// by Eigen and XLA), clamped outside and ±1 from |x| = 9. Branch-free so that loops over
/// slices vectorise. Its error against the f64 tanh is below 5·10⁻⁷, absolute and relative
/// (libm's `tanhf`: 1·10⁻⁷); see the tests.
#[inline]
#[allow(clippy::excessive_precision)] // the published coefficients, as printed
pub fn tanh_f32(x: f32) -> f32 {
    let xc = x.clamp(-CLAMP, CLAMP);
    let x2 = xc * xc;
    let p = x2 * -2.760_768_5e-16 + 2.000_187_9e-13;
    let p = x2 * p + -8.604_671_5e-11;
    let p = x2 * p + 5.122_297e-8;
    let p = x2 * p + 1.485_722_4e-5;
    let p = x2 * p + 6.372_619_3e-4;
    let p = x2 * p + 4.893_524_6e-3;
    let q = x2 * 1.198_258_4e-6 + 1.185_347_1e-4;
    let q = x2 * q + 2.268_434_6e-3;
    let q = x2 * q + 4.893_525_2e-3;
    let r = xc * p / q;
    let a = x.abs();
    if a < TINY {
        x
    } else if a >= SATURATE {
        1.0f32.copysign(x)
    } else {
        r
    }
}

/// Whether `device` is a CPU backend, where [`tanh`] takes the host path.
fn on_host(device: &Device) -> bool {
    #[cfg(feature = "flex")]
    if *device == Device::flex() {
        return true;
    }
    #[cfg(feature = "ndarray")]
    #[allow(deprecated)]
    if *device == Device::ndarray() {
        return true;
    }
    let _ = device;
    false
}

/// Element-wise tanh with the usual gradient `1 − tanh²`; see the module docs.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let device = x.device();
    if !on_host(&device) {
        return activation::tanh(x);
    }
    let shape = x.shape();
    let Ok(v) = x.clone().detach().into_data().try_into_vec::<f32>() else {
        return activation::tanh(x);
    };
    let y: Vec<f32> = v.iter().map(|&a| tanh_f32(a)).collect();
    if !device.is_autodiff() {
        return Tensor::from_data(TensorData::new(y, shape), &device);
    }
    let d: Vec<f32> = y.iter().map(|&t| 1.0 - t * t).collect();
    let y = Tensor::<D>::from_data(TensorData::new(y, shape.clone()), &device);
    let d = Tensor::<D>::from_data(TensorData::new(d, shape), &device);
    y + (x.clone() - x.detach()) * d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rational_tanh_matches_f64_tanh() {
        let (mut worst, mut at, mut rel) = (0.0f64, 0.0, 0.0f64);
        let n = 2_000_000;
        for i in 0..=n {
            let x = -12.0 + 24.0 * i as f64 / n as f64;
            let got = tanh_f32(x as f32) as f64;
            let want = (x as f32 as f64).tanh();
            if (got - want).abs() > worst {
                (worst, at) = ((got - want).abs(), x);
            }
            if want.abs() > 1e-3 {
                rel = rel.max((got - want).abs() / want.abs());
            }
            assert!(got.abs() <= 1.0, "|tanh({x})| = {got} > 1");
        }
        // measured: 4.0e-7 absolute (x = -5.89) and relative; libm's tanhf: 1.0e-7
        assert!(
            worst <= 5e-7 && rel <= 5e-7,
            "worst error {worst:e} at {at}, relative {rel:e}"
        );
        assert_eq!(tanh_f32(0.0), 0.0);
        assert_eq!(tanh_f32(1e-30), 1e-30);
        assert_eq!(tanh_f32(f32::INFINITY), 1.0);
        assert_eq!(tanh_f32(-100.0), -1.0);
        for x in [0.1f32, 0.7, 2.5, 6.0] {
            assert_eq!(tanh_f32(-x), -tanh_f32(x), "odd at {x}");
        }
    }

    #[test]
    fn host_tanh_value_and_gradient_match_burns() {
        let d = crate::ppo::default_device().autodiff();
        let xs: Vec<f32> = (0..64).map(|i| (i as f32 - 31.5) * 0.17).collect();
        let w: Vec<f32> = (0..64).map(|i| 1.0 + 0.01 * i as f32).collect();
        let mk = || Tensor::<2>::from_data(TensorData::new(xs.clone(), [8, 8]), &d).require_grad();
        let wt = Tensor::<2>::from_data(TensorData::new(w.clone(), [8, 8]), &d);
        let vec = |t: Tensor<2>| t.into_data().try_into_vec::<f32>().unwrap();
        // values and d/dx of sum(w · f(x)) for one tanh implementation
        let run = |f: fn(Tensor<2>) -> Tensor<2>| {
            let x = mk();
            let y = f(x.clone());
            let g = (y.clone() * wt.clone()).sum().backward();
            (vec(y), vec(x.grad(&g).unwrap()))
        };
        let (va, ga) = run(tanh);
        let (vb, gb) = run(activation::tanh);
        for i in 0..64 {
            assert!(
                (va[i] - vb[i]).abs() <= 5e-7,
                "value {i}: {} vs {}",
                va[i],
                vb[i]
            );
            // d/dx of w·tanh(x) = w (1 − tanh²), by hand from the f64 tanh
            let t = (xs[i] as f64).tanh();
            let want = w[i] as f64 * (1.0 - t * t);
            assert!((ga[i] as f64 - want).abs() <= 1e-6, "grad {i}");
            assert!((ga[i] - gb[i]).abs() <= 1e-6, "grad {i} vs burn");
        }
    }
}
