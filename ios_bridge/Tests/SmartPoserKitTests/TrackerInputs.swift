import Foundation

@testable import SmartPoserKit

/// Inputs for tracker tests: a steady live stream and a calibration that leaves samples as they are.
enum TrackerInputs {
    static let id = Quaternion(x: 0, y: 0, z: 0, w: 1)

    /// The identity calibration (the devices' frames are the body's).
    static let calibration = Calibration(watchAlignment: .identity, globalFromPhoneRef: .identity, phoneOffset: .identity,
                                         watchOffset: .identity, phoneAccBias: .zero, watchAccBias: .zero)

    static func phone(_ k: Int) -> PhoneSample { DeviceSample(timestamp: Double(k) * 0.04, attitude: id, userAccelerationG: .zero) }
    static func watch(_ k: Int) -> WatchSample {
        DeviceSample(timestamp: Double(k) * 0.04 + 0.001, attitude: id, userAccelerationG: Vec3(0, 0, Double(k % 7) / 100))
    }
    static func uwb(_ k: Int) -> UWBSample { UWBSample(timestamp: Double(k) * 0.04 - 0.002, distance: 0.5 + Double(k % 9) / 100) }

    /// `frames` frames of phone, watch (on time) and UWB (5 Hz), in one arrival order.
    static func steady(frames: Int) -> [SampleInput] {
        (0..<frames).flatMap { k -> [SampleInput] in
            (k % 5 == 0 ? [.uwb(uwb(k))] : []) + [.watch(watch(k)), .phone(phone(k))]
        }
    }

    /// The same inputs through a synchronous session: its poses (`finish()` included) and counters.
    static func synchronous(_ inputs: [SampleInput], _ session: SmartPoserSession) -> (poses: [Pose], stats: SessionStats) {
        var poses: [Pose] = []
        for input in inputs {
            switch input {
            case let .phone(s): poses += session.push(phone: s)
            case let .watch(s): poses += session.push(watch: s)
            case let .uwb(s): poses += session.push(uwb: s)
            case let .event(e): poses += session.push(e)
            }
        }
        poses += session.finish()
        return (poses, session.stats)
    }

    /// Every pose of a stream, until it finishes.
    static func collect(_ poses: AsyncStream<Pose>) async -> [Pose] {
        var out: [Pose] = []
        for await p in poses { out.append(p) }
        return out
    }
}
