/// Every error SmartPoserKit throws on purpose: what was wrong, and where (field, sample or frame index).
public enum SmartPoserError: Error, Equatable, CustomStringConvertible {
    case invalidSample(field: String, index: Int?, reason: String)
    case timestampNotIncreasing(stream: String, index: Int, time: Double, previous: Double)
    case calibration(String)
    case notCalibrated
    case modelMismatch(String)
    case weights(String)
    case fixture(String)

    public var description: String {
        switch self {
        case let .invalidSample(field, index, reason):
            return "\(field)\(index.map { " at sample \($0)" } ?? ""): \(reason)"
        case let .timestampNotIncreasing(stream, index, time, previous):
            return "\(stream) sample \(index): timestamp \(time) s is not after the previous one (\(previous) s)"
        case let .calibration(why): return "calibration: \(why)"
        case .notCalibrated: return "session: calibrate before feeding motion samples"
        case let .modelMismatch(why): return "model refused: \(why)"
        case let .weights(why): return "weights bundle: \(why)"
        case let .fixture(why): return "fixture: \(why)"
        }
    }
}
