import Foundation

/// Every error SmartPoserKit throws on purpose: what was wrong, and where (field, sample or frame index).
///
/// The one error type of the package. `description` and `errorDescription` (LocalizedError) give the same
/// one-line message, so `error.localizedDescription` is readable in an app's UI or log.
public enum SmartPoserError: Error, Equatable, CustomStringConvertible, LocalizedError, Sendable {
    /// A sample or value is not usable (NaN, not a unit quaternion, negative distance...).
    case invalidSample(field: String, index: Int?, reason: String)
    /// A phone sample whose timestamp is not after the previous one.
    case timestampNotIncreasing(stream: String, index: Int, time: Double, previous: Double)
    /// Side-by-side or T-pose calibration failed (too few samples, moved, forearm not horizontal): `phase`
    /// is the one the user must repeat (runtime_ref `CalibrationError`).
    case calibration(phase: CalibrationPhase, reason: String)
    /// A model whose layout, window, rate, lag or I/O differs from this package's.
    case modelMismatch(String)
    /// A weights bundle (`weights.json`) that cannot be read.
    case weights(String)
    /// A golden fixture that cannot be read (tests and the benchmark).
    case fixture(String)
    /// A watch-link message that is not a valid batch (bad magic, version, count or length).
    case watchLink(String)
    /// The Apple framework an adapter needs is not available on this platform.
    case platformUnavailable(String)

    public var description: String {
        switch self {
        case let .invalidSample(field, index, reason):
            return "\(field)\(index.map { " at sample \($0)" } ?? ""): \(reason)"
        case let .timestampNotIncreasing(stream, index, time, previous):
            return "\(stream) sample \(index): timestamp \(time) s is not after the previous one (\(previous) s)"
        case let .calibration(_, why): return "calibration: \(why)"
        case let .modelMismatch(why): return "model refused: \(why)"
        case let .weights(why): return "weights bundle: \(why)"
        case let .fixture(why): return "fixture: \(why)"
        case let .watchLink(why): return "watch link: \(why)"
        case let .platformUnavailable(what): return "not available on this platform: \(what)"
        }
    }

    public var errorDescription: String? { description }

    /// The calibration phase to repeat, for a `.calibration` error (nil for any other).
    public var calibrationPhase: CalibrationPhase? {
        if case let .calibration(phase, _) = self { return phase }
        return nil
    }
}
