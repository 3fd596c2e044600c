/// A checked sample in the session's queues (waiting for calibration): a device sample with its
/// quaternion normalised, or a UWB reading.
enum QueuedSample {
    case device(DeviceSample)
    case uwb(UWBSample)

    var timestamp: Double {
        switch self {
        case let .device(s): return s.timestamp
        case let .uwb(s): return s.timestamp
        }
    }
}
