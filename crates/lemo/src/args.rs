//! Command-line values shared by several commands.

use anyhow::bail;
use clap::ValueEnum;
use tch::Device;

/// Where libtorch computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DeviceArg {
    Cpu,
    Cuda,
}

impl DeviceArg {
    /// The device; `cuda` when libtorch sees none is an error.
    pub fn device(self) -> anyhow::Result<Device> {
        match self {
            DeviceArg::Cpu => Ok(Device::Cpu),
            DeviceArg::Cuda => {
                if !tch::Cuda::is_available() {
                    bail!("--device cuda: libtorch sees no CUDA device");
                }
                Ok(Device::Cuda(0))
            }
        }
    }
}
