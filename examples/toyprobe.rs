#![allow(clippy::all)]
use gearlube_gpu::gpu::Gpu;
use wgpu::util::DeviceExt;
const SRC: &str = r#"
@group(0) @binding(0) var<storage, read_write> s: array<vec2<f32>>;
fn f(t: f32, y: vec2<f32>) -> vec2<f32> { return vec2<f32>(y.y, -1e4 * y.x - 1.0 * y.y + cos(100.0 * t)); }
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
  var y = s[gid.x]; let h = 1e-4; var t = 0.0;
  for (var n = 0u; n < 20000u; n++) {
    let k1 = f(t, y); let k2 = f(t + 0.5*h, y + 0.5*h*k1); let k3 = f(t + 0.5*h, y + 0.5*h*k2); let k4 = f(t + h, y + h*k3);
    y = y + h/6.0*(k1 + 2.0*k2 + 2.0*k3 + k4); t = t + h;
  }
  s[gid.x] = y;
}"#;
fn main() {
    let gpu = Gpu::open(None, false).unwrap();
    let n = 65536usize;
    let m = gpu
        .device
        .create_shader_module(wgpu::ShaderModuleDescriptor {
            label: None,
            source: wgpu::ShaderSource::Wgsl(SRC.into()),
        });
    let pl = gpu
        .device
        .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: None,
            layout: None,
            module: &m,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
    let buf = gpu
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytemuck::cast_slice(&vec![[1.0f32, 0.0]; n]),
            usage: wgpu::BufferUsages::STORAGE,
        });
    let bg = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pl.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: buf.as_entire_binding(),
        }],
    });
    let t = std::time::Instant::now();
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut p = enc.begin_compute_pass(&Default::default());
        p.set_pipeline(&pl);
        p.set_bind_group(0, &bg, &[]);
        p.dispatch_workgroups((n / 64) as u32, 1, 1);
    }
    gpu.queue.submit([enc.finish()]);
    gpu.device
        .poll(wgpu::PollType::wait_indefinitely())
        .unwrap();
    let s = t.elapsed().as_secs_f64();
    println!("toy: {:.3e} steps/s ({:.2}s)", n as f64 * 20000.0 / s, s);
}
