import Foundation

/// The 25-feature frame of docs/frame_layout.md, identical to runtime_ref.features:
/// [d / span, R_p (row-major), R_p^T R_w (row-major), a_p / 30, R_p^T (a_w - a_p) / 30].
public struct FeatureEncoder: Sendable {
    public let armSpan: Double

    public init(armSpan: Double) throws {
        guard armSpan.isFinite, Layout.armSpanRange.contains(armSpan) else {
            throw SmartPoserError.invalidSample(field: "arm_span", index: nil,
                                                reason: "\(armSpan) m is outside the plausible range \(Layout.armSpanRange)")
        }
        self.armSpan = armSpan
    }

    public func encode(phoneRot: Mat3, watchRot: Mat3, phoneAcc: Vec3, watchAcc: Vec3, distance: Double,
                       index: Int? = nil) throws -> [Double] {
        for (name, r) in [("phone_rot", phoneRot), ("watch_rot", watchRot)] {
            guard r.m.allSatisfy({ $0.isFinite }) else { throw SmartPoserError.invalidSample(field: name, index: index, reason: "contains NaN or inf") }
            guard r.rotationDefect <= Layout.rotationTolerance else {
                throw SmartPoserError.invalidSample(field: name, index: index, reason: "not a rotation matrix (defect \(r.rotationDefect))")
            }
        }
        _ = try checkedVector(phoneAcc, field: "phone_acc", index: index)
        _ = try checkedVector(watchAcc, field: "watch_acc", index: index)
        guard distance.isFinite else { throw SmartPoserError.invalidSample(field: "distance", index: index, reason: "contains NaN or inf") }
        guard distance >= 0 else { throw SmartPoserError.invalidSample(field: "distance", index: index, reason: "negative distance") }
        let pT = phoneRot.transpose
        var f = [Double](repeating: 0, count: Layout.nFeatures)
        f[0] = distance / armSpan
        f.replaceSubrange(Layout.phoneRot, with: phoneRot.m)
        f.replaceSubrange(Layout.watchRelRot, with: (pT * watchRot).m)
        f.replaceSubrange(Layout.phoneAcc, with: (phoneAcc * Layout.accScale).array)
        f.replaceSubrange(Layout.watchRelAcc, with: ((pT * (watchAcc - phoneAcc)) * Layout.accScale).array)
        return f
    }
}

/// The 125-frame ring buffer with runtime_ref.StreamingPoser's warm-up: the first frame fills the whole
/// window; pushes 0-4 give no pose (frame n-5 does not exist yet); `ready` from push 124 on.
public struct RollingWindow: Sendable {
    public let window: Int
    public let lag: Int
    private var buffer: [Double]  // 2 x window frames, so the current window is one contiguous slice
    private var stamps: [Double]
    private var head = 0
    public private(set) var count = 0

    public init(window: Int = Layout.window, lag: Int = Layout.outputLag) {
        self.window = window
        self.lag = lag
        buffer = [Double](repeating: 0, count: 2 * window * Layout.nFeatures)
        stamps = [Double](repeating: .nan, count: window)
    }

    public mutating func reset() { count = 0; head = 0 }

    /// Add a frame; returns (frame index n-5, its timestamp, ready) once frame n-5 exists.
    public mutating func push(_ frame: [Double], timestamp: Double) throws -> (index: Int, timestamp: Double, ready: Bool)? {
        guard frame.count == Layout.nFeatures else {
            throw SmartPoserError.invalidSample(field: "frame", index: count, reason: "expected \(Layout.nFeatures) features, got \(frame.count)")
        }
        guard frame.allSatisfy({ $0.isFinite }) else { throw SmartPoserError.invalidSample(field: "frame", index: count, reason: "contains NaN or inf") }
        let n = Layout.nFeatures
        if count == 0 {
            for k in 0..<(2 * window) { buffer.replaceSubrange(k * n..<(k + 1) * n, with: frame) }
            stamps = [Double](repeating: timestamp, count: window)
            head = 0
        } else {
            head = (head + 1) % window
            let slot = (head + window - 1) % window
            buffer.replaceSubrange(slot * n..<(slot + 1) * n, with: frame)
            buffer.replaceSubrange((slot + window) * n..<(slot + window + 1) * n, with: frame)
            stamps[slot] = timestamp
        }
        let pushed = count
        count += 1
        guard pushed >= lag else { return nil }
        return (pushed - lag, stamps[(head + window - 1 - lag) % window], pushed >= window - 1)
    }

    /// The current window, oldest first, (window x 25) row-major.
    public var current: ArraySlice<Double> { buffer[head * Layout.nFeatures..<(head + window) * Layout.nFeatures] }
}

/// A pose: shoulder, elbow, wrist in metres in the shoulder-origin body frame, for one frame.
public struct Pose: Equatable, Sendable {
    public var frameIndex: Int
    public var timestamp: Double
    public var shoulder: Vec3
    public var elbow: Vec3
    public var wrist: Vec3
    /// Corrected phone-watch distance, metres.
    public var distance: Double
    /// False while the window still holds warm-up copies of the first frame.
    public var ready: Bool
}

/// Model output (arm-span units) -> metres.
public struct PoseDecoder: Sendable {
    public let armSpan: Double
    public init(armSpan: Double) { self.armSpan = armSpan }

    public func decode(joints: [Double], distance: Double, frameIndex: Int, timestamp: Double, ready: Bool) -> Pose {
        let s = armSpan
        return Pose(frameIndex: frameIndex, timestamp: timestamp,
                    shoulder: Vec3(joints[0], joints[1], joints[2]) * s, elbow: Vec3(joints[3], joints[4], joints[5]) * s,
                    wrist: Vec3(joints[6], joints[7], joints[8]) * s, distance: distance * s, ready: ready)
    }
}
