// Replays recorded samples through the async API (`SmartPoserTracker`, a recording as its source) and prints
// every pose as a JSON line; a summary of the session's counters goes to stderr.
// Usage: SmartPoserReplay FIXTURE [--weights WEIGHTS_JSON]
//   FIXTURE: `arm_span` and `events` (the conformance fixture's format, see ReplayFixture).
//   The model: WEIGHTS_JSON, else the `weights.json` beside FIXTURE (the fixtures folder's), else the
//   package's default model. Exit codes as the toolkit's: 2 usage, 3 bad input.
import Foundation
import SmartPoserKit

func fail(_ code: Int32, _ message: String) -> Never {
    FileHandle.standardError.write(Data((message + "\n").utf8))
    exit(code)
}

let usage = "usage: SmartPoserReplay FIXTURE [--weights WEIGHTS_JSON]"
var args = Array(CommandLine.arguments.dropFirst())
var weights: URL?
if let i = args.firstIndex(of: "--weights") {
    guard i + 1 < args.count else { fail(2, "\(usage)\nerror: --weights needs a file") }
    weights = URL(fileURLWithPath: args[i + 1])
    args.removeSubrange(i...(i + 1))
}
guard args.count == 1, !args[0].hasPrefix("-") else { fail(2, usage) }
let fixtureURL = URL(fileURLWithPath: args[0])

do {
    let fixture = try ReplayFixture.load(fixtureURL)
    let beside = fixtureURL.deletingLastPathComponent().appendingPathComponent("weights.json")
    let model: StreamingPoseModel
    if let url = weights ?? (FileManager.default.fileExists(atPath: beside.path) ? beside : nil) {
        model = try ReferencePoseModel(url: url).streaming()
    } else {
        model = try defaultModel()
    }
    let session = try SmartPoserSession(model: model, armSpan: fixture.armSpan)
    // a buffer for every event: the printer never loses a pose to the producer
    let tracker = SmartPoserTracker(session: session, sources: [.recording(fixture.events, name: fixtureURL.lastPathComponent)],
                                    poseBuffer: max(1, fixture.events.count))
    for await pose in tracker.poses {
        print(PoseLine.json(pose))
    }
    let s = await tracker.stats
    let lost = await tracker.droppedPoses
    let dropped = s.dropped.filter { $0.value > 0 }.map { "\($0.key.rawValue) \($0.value)" }.sorted().joined(separator: ", ")
    FileHandle.standardError.write(Data(("replayed \(fixture.events.count) events: \(s.poses) poses; accepted \(s.accepted), "
        + "dropped \(s.droppedTotal)\(dropped.isEmpty ? "" : " (\(dropped))"), stale frames \(s.staleFrames), refused frames "
        + "\(s.refusedFrames), calibrations failed \(s.calibrationsFailed), poses lost by the stream \(lost)\n").utf8))
} catch let e as SmartPoserError {
    if case .fixture = e { fail(3, "error: \(e)") }  // it names the file already
    fail(3, "error: \(fixtureURL.path): \(e)")
} catch {
    fail(3, "error: \(fixtureURL.path): \(error)")
}
