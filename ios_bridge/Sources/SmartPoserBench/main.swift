// Release-build benchmark: the pure-Swift reference model's streaming step, p50/p99, on fixtures written by
// `smartposer fixtures OUT`. Usage: SmartPoserBench FIXTURES_DIR [steps]
// (`swift run -c release SmartPoserBench DIR`; `python tools/swift_bench.py DIR` builds and runs it).
import Foundation
import SmartPoserKit

let args = CommandLine.arguments
guard args.count >= 2 else {
    FileHandle.standardError.write("usage: SmartPoserBench FIXTURES_DIR [steps]\n".data(using: .utf8)!)
    exit(2)
}
let dir = URL(fileURLWithPath: args[1])
let steps = args.count > 2 ? Int(args[2]) ?? 2000 : 2000
do {
    let model = try ReferencePoseModel(url: dir.appendingPathComponent("weights.json")).streaming()
    let stream = try BenchStream.load(dir.appendingPathComponent("stream.json"))
    var times: [Double] = []
    let warmup = 200
    for k in 0..<(steps + warmup) {
        let frame = stream.frames[k % stream.frames.count]
        let t0 = DispatchTime.now().uptimeNanoseconds
        _ = try model.push(frame: frame)
        let dt = Double(DispatchTime.now().uptimeNanoseconds - t0) / 1e6
        if k >= warmup { times.append(dt) }
    }
    times.sort()
    let p50 = times[times.count / 2], p99 = times[Int(Double(times.count) * 0.99)]
    print(String(format: "swift reference model streaming step: p50 %.3f ms, p99 %.3f ms, max %.3f ms over %d steps (p99/40ms %.4f)",
                 p50, p99, times.last!, times.count, p99 / 40))
} catch {
    FileHandle.standardError.write("error: \(error)\n".data(using: .utf8)!)
    exit(1)
}
